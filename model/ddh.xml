<!-- Double-pump direct driven hydraulics (DDH): mechanics only.
     A differential cylinder (bore 60 mm, rod 30 mm, stroke 400 mm) lies along world +x; the piston,
     rod and load move together on one slide joint whose range is the stroke. The hydraulic force and
     the external load force are applied by two actuators whose ctrl is the force in N. The hydraulic
     circuit itself (pumps, chambers, valves, accumulator) is not in this file: it is the Python step in
     twin/hydraulics.py. Sources of every number: model/README.md.

     The plant (twin/plant.py, Plant._configure_model) replaces these values from its parameters
     (twin/params.py) after compiling, so the parameters are the one source: option timestep (the
     physics step dt), the slide joint's damping (cylinder.damping_N_s_per_m), stiffness
     (cylinder.spring_N_per_m) and range (0 to cylinder.stroke_m), and the moving bodies' masses
     and inertias (scaled together to cylinder.mass_kg). Everything else is used as written. -->
<mujoco model="ddh">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="1e-4" integrator="implicitfast"/>

  <default>
    <default class="ddh">
      <joint damping="100" solreflimit="0.0005 1" solimplimit="0.99 0.999 0.0001"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="steel" rgba="0.62 0.64 0.68 1"/>
    <material name="chrome" rgba="0.85 0.86 0.9 1"/>
    <material name="barrel" rgba="0.25 0.35 0.55 0.35"/>
    <material name="load" rgba="0.8 0.55 0.2 1"/>
    <material name="motor" rgba="0.15 0.15 0.17 1"/>
    <material name="pump_a" rgba="0.75 0.2 0.2 1"/>
    <material name="pump_b" rgba="0.2 0.35 0.75 1"/>
    <material name="accumulator" rgba="0.85 0.75 0.2 1"/>
  </asset>

  <worldbody>
    <body name="barrel" pos="0 0 0.15" childclass="ddh">
      <!-- Tube from the cap end (x = 0) to the head (x = 0.46); inner bore radius 0.030 m. -->
      <geom name="barrel_tube" class="visual" type="cylinder" fromto="0 0 0 0.46 0 0" size="0.04"
            material="barrel"/>
      <geom name="barrel_cap" class="visual" type="cylinder" fromto="-0.02 0 0 0 0 0" size="0.045"
            material="steel"/>
      <geom name="barrel_head" class="visual" type="cylinder" fromto="0.46 0 0 0.48 0 0" size="0.045"
            material="steel"/>
      <body name="piston" pos="0.015 0 0">
        <!-- x = qpos: 0 fully retracted (piston against the cap), 0.4 fully extended. -->
        <joint name="slide" type="slide" axis="1 0 0" range="0 0.4"/>
        <inertial pos="0.2 0 0" mass="5" diaginertia="0.01 0.1 0.1"/>
        <geom name="piston_disc" class="visual" type="cylinder" fromto="-0.015 0 0 0.015 0 0"
              size="0.03" material="steel"/>
        <geom name="rod" class="visual" type="cylinder" fromto="0.015 0 0 0.6 0 0" size="0.015"
              material="chrome"/>
        <body name="load" pos="0.7 0 0">
          <inertial pos="0 0 0" mass="95" diaginertia="0.63 0.63 0.63"/>
          <geom name="load_block" class="visual" type="box" size="0.1 0.1 0.1" material="load"/>
        </body>
      </body>
    </body>

    <!-- Power unit: visual only (the motor and pump dynamics are in twin/motor.py and
         twin/hydraulics.py). One shaft along +x: motor, then pump A, then pump B. -->
    <body name="power_unit" pos="0 -0.3 0.15" childclass="ddh">
      <geom name="motor_housing" class="visual" type="cylinder" fromto="0 0 0 0.18 0 0" size="0.06"
            material="motor"/>
      <geom name="pump_a_housing" class="visual" type="cylinder" fromto="0.19 0 0 0.27 0 0"
            size="0.045" material="pump_a"/>
      <geom name="pump_b_housing" class="visual" type="cylinder" fromto="0.28 0 0 0.35 0 0"
            size="0.04" material="pump_b"/>
      <geom name="shaft" class="visual" type="cylinder" fromto="-0.03 0 0 0.37 0 0" size="0.008"
            material="chrome"/>
      <geom name="accumulator_shell" class="visual" type="capsule" fromto="0.43 0 0 0.57 0 0"
            size="0.045" material="accumulator"/>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl = p_A*A_A - p_B*A_B [N], set by the hydraulic step every physics step. -->
    <motor name="hydraulic_force" joint="slide" gear="1"/>
    <!-- ctrl = F [N], the paper's load force (positive F opposes extension, paper eq. 7). -->
    <motor name="load_force" joint="slide" gear="-1"/>
  </actuator>

  <sensor>
    <jointpos name="position" joint="slide"/>
    <jointvel name="velocity" joint="slide"/>
    <actuatorfrc name="hydraulic_force" actuator="hydraulic_force"/>
    <actuatorfrc name="load_force" actuator="load_force"/>
    <jointlimitfrc name="end_stop_force" joint="slide"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0.2"/>
  </keyframe>
</mujoco>
