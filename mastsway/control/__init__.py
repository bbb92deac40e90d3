"""Active sway damping: a discrete controller designed on the linear mast and run in closed loop
with the nonlinear one.

plant (actuator, sensors, the linear plant), design (discrete LQG), controller_file (ctrl.toml),
closed_loop (the nonlinear mast with the controller in the loop), robustness (``control check``).
"""
