"""mastsway.campaign"""
