"""mastsway.identification"""
