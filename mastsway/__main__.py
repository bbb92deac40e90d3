"""python -m mastsway (through the launcher: a running command server takes the command)"""
from mastsway.launcher import main

main()
