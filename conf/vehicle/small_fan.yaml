# A second, smaller shrouded fan (issue 11, item 5): not from the paper, a user-vehicle example.
# Scaling rule from conf/vehicle/shrouded_fan.yaml (source "assumed" for every value):
#   mass x 0.5; every length x s = 0.8 (rotor radius, chord, root cut-out, hub heights, shroud
#   diameter, lip height); drag areas x s^2 = 0.64; inertia x 0.5 s^2 = 0.32 (mass x length^2);
#   tip speed kept (Omega / s: same Mach number and advance ratio at a given airspeed);
#   non-dimensional values unchanged (blades, lift slope, profile drag, twist, vortex-ring
#   floor, shroud k_chi, K_M and damping coefficients).  Air density: the same 100 m ISA.
mass_kg: 40.775           # kg; assumed, 0.5 x 81.55
inertia_kgm2: [4.0, 4.0, 7.36]  # kg m^2 (Ixx, Iyy, Izz); assumed, 0.32 x [12.5, 12.5, 23.0]
air_density_kgm3: 1.2133  # kg/m^3; ISA at 100 m (the flight altitude)
shroud_diameter_m: 1.52   # m; assumed, 0.8 x 1.9
rotor:
  radius_m: 0.44          # m; assumed, 0.8 x 0.55
  omega_radps: 392.699081 # rad/s; assumed, 314.159265 / 0.8 (tip speed 172.8 m/s kept)
  blades: 3               # per rotor; assumed (unchanged)
  chord_m: 0.048          # m; assumed, 0.8 x 0.06 (solidity 0.104 kept)
  lift_slope_per_rad: 5.7 # 1/rad; assumed (unchanged)
  profile_drag: 0.010     # -; assumed (unchanged)
  twist_deg: -10.0        # deg, linear, root to tip; assumed (unchanged)
  root_cutout_m: 0.10     # m; assumed, 0.8 x 0.125
  hub_z_upper_m: -0.08    # m, body z (down) of the upper hub from the c.g.; assumed, 0.8 x -0.10
  hub_z_lower_m: 0.024    # m, body z of the lower hub; assumed, 0.8 x 0.03
  vrs_min_inflow: 0.05    # -, floor of sqrt(mu^2+lambda^2) in the momentum equation; assumed (unchanged)
  newton_iterations: 8    # -, inflow Newton iterations; assumed (unchanged)
shroud:
  k_chi: 0.15             # -, ram-drag turning factor; assumed (unchanged)
  f_x_m2: 0.16            # m^2, edgewise parasite drag area; assumed, 0.64 x 0.25
  f_z_m2: 0.192           # m^2, axial parasite drag area; assumed, 0.64 x 0.30
  h_m_m: 0.08             # m, lip height of the ram-drag force above the c.g.; assumed, 0.8 x 0.10
  K_M: 0.05               # -, Munk pitching-moment coefficient; assumed (unchanged)
  Cl_p: -0.1              # -, roll damping per p D/(2 Vf); assumed (unchanged)
  Cm_q: -0.1              # -, pitch damping per q D/(2 Vf); assumed (unchanged)
  Cn_r: -0.01             # -, yaw damping per r D/(2 Vf); assumed (unchanged)
