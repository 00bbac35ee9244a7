"""The machine: parameters (SI), the circuit as pure functions, the motor, the energy lines,
the compiled physics step (coupling), the plant over MuJoCo, the boom, the physics-only model,
the motor's electrical side and the oil's thermal node, the servo valve of a valve-controlled
drive (not yet in a plant), the sensor model and the time signals (references, loads, speed
profiles) with their configs."""
