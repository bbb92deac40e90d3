"""mastsway.measurements"""
