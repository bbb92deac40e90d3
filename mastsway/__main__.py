"""python -m mastsway"""
from mastsway.cli import main

main()
