# The `paper` twin with the racket and airframe effects off: the shipped `real` policy then juggles
# most trials to the battery limit (360 s), so `jugglerl experiment real-world --twin scripts/twin_speed.yaml`
# times the lockstep twin on trials as long as a robust policy's (BENCHMARKS.md, issue 13, "Speed").
# Sensing (mocap, IMU, the deployment's filters), LCP transport and battery stay as in `paper`: they
# and the runtime are what a lockstep sub-step costs; the racket and airframe effects cost nothing.
preset: paper
racket:
  enabled: false
vehicle:
  enabled: false
