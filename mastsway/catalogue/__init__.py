"""The mast catalogue as a product engineer uses it: the joint model's calibration and fleet charts."""
