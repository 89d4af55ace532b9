# jugglerl parameter file: every physical parameter of the simulator.
# Units are SI (m, s, kg, N, rad); the comment after each field gives its meaning and unit.
# Missing fields take the paper's defaults. Load with: jugglerl train/eval/play --params FILE
# The paper's values (Tab. I and shared/REFERENCE.md). Regenerate: jugglerl sysid params --out FILE
quad:  # Quadrotor parameters.
  mass: 1.09  # Total mass including the racket, kg.
  inertia: [0.00529, 0.00562, 0.0078]  # Diagonal inertia about the body axes at the CoG, kg m^2.
  k_f: 5.39e-06  # Thrust coefficient: rotor force f = k_f * Omega^2, N/(rad/s)^2.
  k_m: 1.52164e-07  # Moment constant: rotor drag torque = k_m * Omega^2, N m/(rad/s)^2 (reference code's air.yaml).
  omega_max: 1356.6  # Maximum rotor speed, rad/s (9.93 N per rotor at the default k_f; reference code's air.yaml).
  motor_time_constant: 0.0272  # First-order rotor-speed lag T_m, s, integrated exactly (reference code's air.yaml; its Euler step at 20 ms behaves like ~15 ms, see docs/physics.md).
  arm_length: 0.125  # Distance of each rotor from the CoG, m (X layout, rotors at 45, 135, 225, 315 deg).
  gravity: 9.81  # Gravity magnitude, m/s^2 (world z is up).
  rotor_thrust_scale: [1.0, 1.0, 1.0, 1.0]  # Per-rotor factor on k_f and k_m (motor-to-motor spread); the mixer assumes 1 (the twin sets it).
ball:  # Ball parameters.
  mass: 0.0472  # Ball mass, kg (the paper's generalisation test uses 0.005).
  radius: 0.02  # Ball radius, m (the reference code used 0.04).
  drag_coefficient: 0.47  # Drag coefficient C_d of a sphere.
  air_density: 1.225  # Air density rho, kg/m^3.
racket:  # Racket parameters.
  offset: 0.055  # Height of the racket centre above the CoG along body z, m.
  sweet_radius: 0.055  # Radius of the sweet spot, m (restitution e_sweet inside).
  outer_radius: 0.055  # Outer radius of the racket, m; the annulus sweet_radius..outer_radius uses e_outer.
  e_sweet: 0.82  # Restitution in the sweet spot (per-env values override it, see SimState.e_sweet), in the meaning ``restitution_meaning`` gives it.
  e_outer: 0.64  # Restitution in the outer annulus (same meaning).
  restitution_meaning: drop_test  # 'drop_test' (default, the paper's meaning): e is the rebound/approach speed ratio of a ball dropped on the free, hovering drone at that contact point, drone recoil included (the paper measured 0.82 / 0.64 this way); the impulse is then j = (1 + e) m_ball u_n. 'intrinsic': e is the two-body impulse's own coefficient, j = (1 + e) u_n / k, which a drop test sees as (e - mu) / (1 + mu) with mu = m_ball k - 1 (0.82 -> 0.745 at the centre). Identical when the drone ignores impacts.
  friction: 0.0  # Coulomb friction coefficient mu of the ball on the racket (0: frictionless).
controller:  # Rate controller and mixer parameters.
  kp: [30.0, 30.0, 12.0]  # Proportional gain per axis, 1/s.
  ki: [3.0, 3.0, 3.0]  # Integral gain per axis, 1/s^2.
  kd: [0.1, 0.1, 0.0]  # Derivative gain on the filtered measured rate, dimensionless.
  integral_limit: 0.5  # Anti-windup clamp on the integral state, rad.
  rate_filter_alpha: 0.8  # Low-pass weight of the new rate sample for the derivative (1: no filtering).
dt: 0.005  # Physics sub-step, s.
control_dt: 0.02  # Control period (one env step), s; must be an integer multiple of dt.
ball_drag: true  # Apply quadratic drag to the ball.
ball_reaction: true  # Apply the impact reaction impulse to the drone (False: drone has infinite mass in impacts).
