<!-- A small crane arm lifted by the DDH cylinder (mechanics only; the circuit is twin/hydraulics.py).
     A boom hinged to a base at O lifts a payload at its tip; the cylinder's barrel is hinged to
     the base at B and its rod is pinned to the boom at R: a closed kinematic loop, closed by a
     connect equality (rod end = boom pin). Gravity -z. All hinge axes are -y, so a positive angle
     turns +x towards +z (the boom rises). The cylinder is the named slide joint "slide" with the
     force actuators "hydraulic_force" and "load_force", as in ddh.xml; twin/plant.py couples the
     circuit to it the same way. Sources and reasons for every number: model/README.md.

     Geometry (world frame, metres): O = (0, 0, 1.0); B = (0.2, 0, 0.4); R on the boom axis 0.6
     from O; pin-to-pin length of the retracted cylinder 0.62, stroke 0.4 (the paper's). Boom
     2.0 m, 40 kg; payload 0.2 m cube at the tip, 100 kg by default (plant.mechanism.payload_kg).

     The payload has a free joint and two welds: "payload_hook" to the boom's tip and
     "payload_stand" to the world; the plant switches them at mechanism.attach_s / release_s,
     each at the relative pose of that instant (twin/boom.py). -->
<mujoco model="ddh boom">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="1e-4" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <default class="ddh">
      <joint damping="0" solreflimit="0.0005 1" solimplimit="0.99 0.999 0.0001"/>
      <equality solref="0.0002 1" solimp="0.99999 0.99999 0.001 0.5 2"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="steel" rgba="0.62 0.64 0.68 1"/>
    <material name="chrome" rgba="0.85 0.86 0.9 1"/>
    <material name="barrel" rgba="0.25 0.35 0.55 0.35"/>
    <material name="boom" rgba="0.9 0.65 0.1 1"/>
    <material name="load" rgba="0.8 0.55 0.2 1"/>
    <material name="base" rgba="0.3 0.3 0.32 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="ddh">
      <geom name="base_column" class="visual" type="box" pos="0.05 0 0.5" size="0.06 0.06 0.5"
            material="base"/>
      <geom name="base_foot" class="visual" type="box" pos="0.1 0 0.02" size="0.3 0.2 0.02"
            material="base"/>
      <site name="boom_pivot" pos="0 0 1.0"/>
      <site name="barrel_pivot" pos="0.2 0 0.4"/>
    </body>

    <body name="boom" pos="0 0 1.0" childclass="ddh">
      <joint name="boom" type="hinge" axis="0 -1 0" range="-0.6 1.2"/>
      <inertial pos="1.0 0 0" mass="40" diaginertia="0.05 13.35 13.35"/>
      <geom name="boom_beam" class="visual" type="box" pos="1.0 0 0" size="1.0 0.04 0.06"
            material="boom"/>
      <site name="rod_pin" pos="0.6 0 0"/>
      <site name="tip" pos="2.0 0 -0.16"/>
      <site name="hook" pos="2.0 0 -0.26"/>
    </body>

    <body name="barrel" pos="0.2 0 0.4" childclass="ddh">
      <joint name="barrel" type="hinge" axis="0 -1 0"/>
      <inertial pos="0.23 0 0" mass="6" diaginertia="0.003 0.11 0.11"/>
      <geom name="barrel_tube" class="visual" type="cylinder" fromto="0 0 0 0.46 0 0" size="0.04"
            material="barrel"/>
      <geom name="barrel_cap" class="visual" type="cylinder" fromto="-0.02 0 0 0 0 0" size="0.045"
            material="steel"/>
      <geom name="barrel_head" class="visual" type="cylinder" fromto="0.46 0 0 0.48 0 0"
            size="0.045" material="steel"/>
      <body name="piston" pos="0.02 0 0">
        <joint name="slide" type="slide" axis="1 0 0" range="0 0.4"/>
        <inertial pos="0.3 0 0" mass="3" diaginertia="0.0003 0.09 0.09"/>
        <geom name="piston_disc" class="visual" type="cylinder" fromto="-0.015 0 0 0.015 0 0"
              size="0.03" material="steel"/>
        <geom name="rod" class="visual" type="cylinder" fromto="0.015 0 0 0.6 0 0" size="0.015"
              material="chrome"/>
        <site name="rod_end" pos="0.6 0 0"/>
      </body>
    </body>

    <body name="payload" pos="2.0 0 0.74" childclass="ddh">
      <freejoint name="payload"/>
      <inertial pos="0 0 0" mass="100" diaginertia="0.667 0.667 0.667"/>
      <geom name="payload_block" class="visual" type="box" size="0.1 0.1 0.1" material="load"/>
    </body>
  </worldbody>

  <equality>
    <connect name="linkage" class="ddh" site1="rod_end" site2="rod_pin"/>
    <weld name="payload_hook" class="ddh" body1="payload" body2="boom" active="true"/>
    <weld name="payload_stand" class="ddh" body1="payload" active="false"/>
  </equality>

  <actuator>
    <motor name="hydraulic_force" joint="slide" gear="1"/>
    <motor name="load_force" joint="slide" gear="-1"/>
  </actuator>

  <sensor>
    <!-- the end stops' force alone (the slide's constraint force also holds the linkage's) -->
    <jointlimitfrc name="end_stop_force" joint="slide"/>
  </sensor>
</mujoco>
