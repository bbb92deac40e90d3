"""mastsway.physics"""
