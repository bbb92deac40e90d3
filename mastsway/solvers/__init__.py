"""mastsway.solvers"""
