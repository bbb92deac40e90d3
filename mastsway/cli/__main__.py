"""python -m mastsway.cli"""
from mastsway.cli import main

main()
