"""Vehicle: parameters, coaxial blade-element rotor, shroud aerodynamics, 6-DOF equations, trim."""
