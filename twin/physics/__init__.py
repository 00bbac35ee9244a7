"""The machine: parameters (SI), the circuit as pure functions, the motor, the energy lines,
the compiled physics step (coupling), the plant over MuJoCo, the boom, the physics-only model,
the sensor model and the time signals (references, loads, speed profiles) with their configs."""
