"""mastsway.model"""
