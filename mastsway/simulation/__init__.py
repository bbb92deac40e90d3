"""mastsway.simulation"""
