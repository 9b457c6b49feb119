# The shrouded-fan coaxial-rotor VTOL UAV of the paper. Every value: unit, source.
# "assumed" values are MODELING.md section 2/4 starting points, not paper data.
mass_kg: 81.55            # kg; paper Table 1: 800 N maximum weight / g
inertia_kgm2: [12.5, 12.5, 23.0]  # kg m^2 (Ixx, Iyy, Izz); assumed, half the mass in the torus at r~0.75 m; Ixz = 0 by symmetry
air_density_kgm3: 1.2133  # kg/m^3; ISA at 100 m (paper's flight altitude)
shroud_diameter_m: 1.9    # m; paper Table 1, overall diameter D (S = pi D^2/4)
rotor:
  radius_m: 0.55          # m; paper Table 1, rotor diameter 1.1 m
  omega_radps: 314.159265 # rad/s; paper Table 1, 3000 rpm
  blades: 3               # per rotor; paper text
  chord_m: 0.06           # m; assumed (solidity 0.104)
  lift_slope_per_rad: 5.7 # 1/rad; assumed
  profile_drag: 0.010     # -; assumed mean profile drag coefficient delta
  twist_deg: -10.0        # deg, linear, root to tip; assumed
  root_cutout_m: 0.125    # m; paper Table 1 hub diameter 0.25 m
  hub_z_upper_m: -0.10    # m, body z (down) of the upper hub from the c.g.; assumed
  hub_z_lower_m: 0.03     # m, body z of the lower hub; assumed
  vrs_min_inflow: 0.05    # -, floor of sqrt(mu^2+lambda^2) in the momentum equation (vortex-ring clip); assumed, half the hover inflow
  newton_iterations: 8    # -, inflow Newton iterations (converges to round-off in <6 from the start used)
shroud:
  k_chi: 0.15             # -, ram-drag turning factor; assumed (MODELING.md s.4)
  f_x_m2: 0.25            # m^2, edgewise parasite drag area; assumed
  f_z_m2: 0.30            # m^2, axial parasite drag area; assumed
  h_m_m: 0.10             # m, lip height of the ram-drag force above the c.g.; assumed
  K_M: 0.05               # -, Munk pitching-moment coefficient; assumed
  Cl_p: -0.1              # -, roll damping per p D/(2 Vf); assumed
  Cm_q: -0.1              # -, pitch damping per q D/(2 Vf); assumed
  Cn_r: -0.01             # -, yaw damping per r D/(2 Vf); assumed
