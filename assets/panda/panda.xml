<!--
  Franka Emika Panda (FER) arm, authored for raptar_twin.

  Kinematics: Franka's published modified-DH parameters (Craig convention: body i = Rx(alpha_i-1) Tx(a_i-1)
  Rz(q_i) Tz(d_i)), written as MJCF body pos = (a, -d sin(alpha), d cos(alpha)), axisangle = (1 0 0 alpha).
  Joint limits and torque limits: Franka datasheet ("Limits for Panda"), equal to raptar_twin.robot_profile.PANDA.
  Link masses, centres of mass and inertia tensors: Franka's published dynamic parameters (also in franka_description).
  Collision geometry: primitives fitted to the Panda link meshes (see README.md in this folder and bench/collision_fit.py).

  Classes: "panda" (childclass of link0), "panda_collision" (group 3, contype=conaffinity=1), "panda_visual" /
  "panda_visual_dark" (group 2, no contacts), "panda_shoulder" / "panda_wrist" (joint + position actuator
  defaults), "panda_frame" (sites). Attach tools at body/site "flange".
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1"/>
      <site group="4" size="0.005" rgba="1 0 0 1"/>
      <default class="panda_shoulder">
        <joint damping="120"/>
        <position kp="12000" forcerange="-87 87"/>
      </default>
      <default class="panda_wrist">
        <joint damping="15"/>
        <position kp="3000" forcerange="-12 12"/>
      </default>
      <default class="panda_collision">
        <geom group="3" contype="1" conaffinity="1" condim="3" density="0" rgba="0.9 0.5 0.1 0.5"/>
      </default>
      <default class="panda_visual">
        <geom group="2" contype="0" conaffinity="0" density="0" rgba="0.95 0.95 0.95 1"/>
        <default class="panda_visual_dark">
          <geom rgba="0.25 0.25 0.27 1"/>
        </default>
      </default>
      <default class="panda_frame">
        <site type="sphere" size="0.005" rgba="1 0 0 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda" gravcomp="1">
      <inertial pos="-0.041018 -0.00014 0.049974" mass="0.629769" fullinertia="0.00315 0.00388 0.004285 8.2904e-07 0.00015 8.2299e-06"/>
      <geom name="link0_c0" class="panda_collision" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.0579"/>
      <geom name="link0_c1" class="panda_collision" type="cylinder" fromto="-0.01 0 0 -0.01 0 0.0874" size="0.08"/>
      <geom name="link0_c2" class="panda_collision" type="cylinder" fromto="-0.01 0 0.085 -0.01 0 0.124" size="0.069"/>
      <geom name="link0_c3" class="panda_collision" type="box" pos="-0.097 0 0.0303" size="0.037 0.058 0.0303"/>
      <geom name="link0_c4" class="panda_collision" type="box" pos="-0.0798 0 0.0775" quat="0.9385998 0 -0.3450077 0" size="0.0534 0.0579 0.0214"/>
      <geom name="link0_c5" class="panda_collision" type="box" pos="-0.0692 -0.0642 0.0482" size="0.0159 0.0143 0.0146"/>
      <geom name="link0_c6" class="panda_collision" type="cylinder" fromto="-0.02 0 0 -0.02 0 0.0147" size="0.0971"/>
      <geom name="link0_c7" class="panda_collision" type="box" pos="-0.1445 0 0.006" size="0.0096 0.07 0.006"/>
      <geom name="link0_c8" class="panda_collision" type="box" pos="-0.115 0 0.006" size="0.02 0.0775 0.006"/>
      <geom name="link0_c9" class="panda_collision" type="box" pos="-0.0775 0 0.006" size="0.0175 0.083 0.006"/>
      <geom name="link0_v0" class="panda_visual" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.0579"/>
      <geom name="link0_v1" class="panda_visual" type="cylinder" fromto="-0.01 0 0 -0.01 0 0.0874" size="0.08"/>
      <geom name="link0_v2" class="panda_visual" type="cylinder" fromto="-0.01 0 0.085 -0.01 0 0.124" size="0.069"/>
      <geom name="link0_v3" class="panda_visual" type="box" pos="-0.097 0 0.0303" size="0.037 0.058 0.0303"/>
      <geom name="link0_v4" class="panda_visual" type="box" pos="-0.0798 0 0.0775" quat="0.9385998 0 -0.3450077 0" size="0.0534 0.0579 0.0214"/>
      <geom name="link0_v5" class="panda_visual" type="box" pos="-0.0692 -0.0642 0.0482" size="0.0159 0.0143 0.0146"/>
      <geom name="link0_v6" class="panda_visual" type="cylinder" fromto="-0.02 0 0 -0.02 0 0.0147" size="0.0971"/>
      <geom name="link0_v7" class="panda_visual" type="box" pos="-0.1445 0 0.006" size="0.0096 0.07 0.006"/>
      <geom name="link0_v8" class="panda_visual" type="box" pos="-0.115 0 0.006" size="0.02 0.0775 0.006"/>
      <geom name="link0_v9" class="panda_visual" type="box" pos="-0.0775 0 0.006" size="0.0175 0.083 0.006"/>
      <!-- modified DH of joint1: a=0, d=0.333, alpha=0 -->
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial pos="0.003875 0.002081 -0.04762" mass="4.970684" fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="joint1" class="panda_shoulder" range="-2.8973 2.8973"/>
        <geom name="link1_c0" class="panda_collision" type="cylinder" fromto="0 0 -0.192 0 0 -0.1426" size="0.0562"/>
        <geom name="link1_c1" class="panda_collision" type="cylinder" fromto="0 -0.0656 0 0 0 0" size="0.0579"/>
        <geom name="link1_c2" class="panda_collision" type="sphere" pos="0 -0.077 0" size="0.0562"/>
        <geom name="link1_c3" class="panda_collision" type="capsule" fromto="0 0 -0.1316 0 -0.0513 -0.0239" size="0.0573"/>
        <geom name="link1_v0" class="panda_visual" type="cylinder" fromto="0 0 -0.192 0 0 -0.1426" size="0.0562"/>
        <geom name="link1_v1" class="panda_visual" type="cylinder" fromto="0 -0.0656 0 0 0 0" size="0.0579"/>
        <geom name="link1_v2" class="panda_visual" type="sphere" pos="0 -0.077 0" size="0.0562"/>
        <geom name="link1_v3" class="panda_visual" type="capsule" fromto="0 0 -0.1316 0 -0.0513 -0.0239" size="0.0573"/>
        <!-- modified DH of joint2: a=0, d=0, alpha=-pi/2 -->
        <body name="link2" pos="0 0 0" axisangle="1 0 0 -1.5707963267948966" gravcomp="1">
          <inertial pos="-0.003141 -0.02872 0.003495" mass="0.646926" fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="joint2" class="panda_shoulder" range="-1.7628 1.7628"/>
          <geom name="link2_c0" class="panda_collision" type="cylinder" fromto="0 -0.194 0 0 -0.1426 0" size="0.0562"/>
          <geom name="link2_c1" class="panda_collision" type="cylinder" fromto="0 0 0.0656 0 0 0" size="0.0579"/>
          <geom name="link2_c2" class="panda_collision" type="sphere" pos="0 0 0.077" size="0.0562"/>
          <geom name="link2_c3" class="panda_collision" type="capsule" fromto="0 -0.1316 0 0 -0.0239 0.0513" size="0.0573"/>
          <geom name="link2_v0" class="panda_visual" type="cylinder" fromto="0 -0.194 0 0 -0.1426 0" size="0.0562"/>
          <geom name="link2_v1" class="panda_visual" type="cylinder" fromto="0 0 0.0656 0 0 0" size="0.0579"/>
          <geom name="link2_v2" class="panda_visual" type="sphere" pos="0 0 0.077" size="0.0562"/>
          <geom name="link2_v3" class="panda_visual" type="capsule" fromto="0 -0.1316 0 0 -0.0239 0.0513" size="0.0573"/>
          <!-- modified DH of joint3: a=0, d=0.316, alpha=pi/2 -->
          <body name="link3" pos="0 -0.316 0" axisangle="1 0 0 1.5707963267948966" gravcomp="1">
            <inertial pos="0.027518 0.039252 -0.066502" mass="3.228604" fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3" class="panda_shoulder" range="-2.8973 2.8973"/>
            <geom name="link3_c0" class="panda_collision" type="cylinder" fromto="0 0 -0.121 0 0 -0.066" size="0.0551"/>
            <geom name="link3_c1" class="panda_collision" type="sphere" pos="0 0 -0.066" size="0.058"/>
            <geom name="link3_c2" class="panda_collision" type="cylinder" fromto="0.0825 0.0005 0 0.0825 0.085 0" size="0.0559"/>
            <geom name="link3_c3" class="panda_collision" type="sphere" pos="0.0825 0.062 0" size="0.0595"/>
            <geom name="link3_c4" class="panda_collision" type="box" pos="0.0289 0.056 -0.0252" size="0.0172 0.028 0.0252"/>
            <geom name="link3_c5" class="panda_collision" type="box" pos="0.0227 0.0273 -0.007" size="0.0124 0.0457 0.0199"/>
            <geom name="link3_c6" class="panda_collision" type="box" pos="0.0443 0.0138 -0.082" size="0.0144 0.0322 0.0101"/>
            <geom name="link3_c7" class="panda_collision" type="box" pos="0.0533 0.0323 -0.0587" size="0.0288 0.0507 0.0137"/>
            <geom name="link3_v0" class="panda_visual" type="cylinder" fromto="0 0 -0.121 0 0 -0.066" size="0.0551"/>
            <geom name="link3_v1" class="panda_visual" type="sphere" pos="0 0 -0.066" size="0.058"/>
            <geom name="link3_v2" class="panda_visual" type="cylinder" fromto="0.0825 0.0005 0 0.0825 0.085 0" size="0.0559"/>
            <geom name="link3_v3" class="panda_visual" type="sphere" pos="0.0825 0.062 0" size="0.0595"/>
            <geom name="link3_v4" class="panda_visual" type="box" pos="0.0289 0.056 -0.0252" size="0.0172 0.028 0.0252"/>
            <geom name="link3_v5" class="panda_visual" type="box" pos="0.0227 0.0273 -0.007" size="0.0124 0.0457 0.0199"/>
            <geom name="link3_v6" class="panda_visual" type="box" pos="0.0443 0.0138 -0.082" size="0.0144 0.0322 0.0101"/>
            <geom name="link3_v7" class="panda_visual" type="box" pos="0.0533 0.0323 -0.0587" size="0.0288 0.0507 0.0137"/>
            <!-- modified DH of joint4: a=0.0825, d=0, alpha=pi/2 -->
            <body name="link4" pos="0.0825 0 0" axisangle="1 0 0 1.5707963267948966" gravcomp="1">
              <inertial pos="-0.05317 0.104419 0.027454" mass="3.587895" fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" class="panda_shoulder" range="-3.0718 -0.0698"/>
              <geom name="link4_c0" class="panda_collision" type="cylinder" fromto="-0.0825 0.124 0 -0.0825 0.066 0" size="0.0551"/>
              <geom name="link4_c1" class="panda_collision" type="sphere" pos="-0.0825 0.066 0" size="0.0579"/>
              <geom name="link4_c2" class="panda_collision" type="cylinder" fromto="0 0 0.0005 0 0 0.085" size="0.0559"/>
              <geom name="link4_c3" class="panda_collision" type="sphere" pos="0 0 0.062" size="0.0598"/>
              <geom name="link4_c4" class="panda_collision" type="box" pos="-0.0535 0.0253 0.056" size="0.0171 0.0254 0.028"/>
              <geom name="link4_c5" class="panda_collision" type="box" pos="-0.0599 0.0071 0.0273" size="0.0125 0.0198 0.0457"/>
              <geom name="link4_c6" class="panda_collision" type="box" pos="-0.0382 0.082 0.0138" size="0.0143 0.01 0.0322"/>
              <geom name="link4_c7" class="panda_collision" type="box" pos="-0.029 0.0586 0.0323" size="0.0285 0.0136 0.0507"/>
              <geom name="link4_v0" class="panda_visual" type="cylinder" fromto="-0.0825 0.124 0 -0.0825 0.066 0" size="0.0551"/>
              <geom name="link4_v1" class="panda_visual" type="sphere" pos="-0.0825 0.066 0" size="0.0579"/>
              <geom name="link4_v2" class="panda_visual" type="cylinder" fromto="0 0 0.0005 0 0 0.085" size="0.0559"/>
              <geom name="link4_v3" class="panda_visual" type="sphere" pos="0 0 0.062" size="0.0598"/>
              <geom name="link4_v4" class="panda_visual" type="box" pos="-0.0535 0.0253 0.056" size="0.0171 0.0254 0.028"/>
              <geom name="link4_v5" class="panda_visual" type="box" pos="-0.0599 0.0071 0.0273" size="0.0125 0.0198 0.0457"/>
              <geom name="link4_v6" class="panda_visual" type="box" pos="-0.0382 0.082 0.0138" size="0.0143 0.01 0.0322"/>
              <geom name="link4_v7" class="panda_visual" type="box" pos="-0.029 0.0586 0.0323" size="0.0285 0.0136 0.0507"/>
              <!-- modified DH of joint5: a=-0.0825, d=0.384, alpha=-pi/2 -->
              <body name="link5" pos="-0.0825 0.384 0" axisangle="1 0 0 -1.5707963267948966" gravcomp="1">
                <inertial pos="-0.011953 0.041065 -0.038437" mass="1.225946" fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="joint5" class="panda_wrist" range="-2.8973 2.8973"/>
                <geom name="link5_c0" class="panda_collision" type="cylinder" fromto="0 0 -0.259 0 0 -0.21" size="0.0555"/>
                <geom name="link5_c1" class="panda_collision" type="capsule" fromto="0 -0.0006 -0.2247 0 0.0384 -0.2032" size="0.056"/>
                <geom name="link5_c2" class="panda_collision" type="capsule" fromto="0 0.0437 -0.1964 0 0.0674 -0.1621" size="0.0387"/>
                <geom name="link5_c3" class="panda_collision" type="box" pos="0 0.0859 -0.1128" quat="0.9986664 -0.05162704 0 0" size="0.0323 0.0207 0.0446"/>
                <geom name="link5_c4" class="panda_collision" type="box" pos="-0.0001 0.0959 -0.044" quat="0.9984796 -0.05512205 0 0" size="0.0405 0.0237 0.0252"/>
                <geom name="link5_c5" class="panda_collision" type="cylinder" fromto="0 0.0158 0 0 0.113 0" size="0.0523"/>
                <geom name="link5_c6" class="panda_collision" type="sphere" pos="0 0.095 0" size="0.0465"/>
                <geom name="link5_v0" class="panda_visual" type="cylinder" fromto="0 0 -0.259 0 0 -0.21" size="0.0555"/>
                <geom name="link5_v1" class="panda_visual" type="capsule" fromto="0 -0.0006 -0.2247 0 0.0384 -0.2032" size="0.056"/>
                <geom name="link5_v2" class="panda_visual" type="capsule" fromto="0 0.0437 -0.1964 0 0.0674 -0.1621" size="0.0387"/>
                <geom name="link5_v3" class="panda_visual" type="box" pos="0 0.0859 -0.1128" quat="0.9986664 -0.05162704 0 0" size="0.0323 0.0207 0.0446"/>
                <geom name="link5_v4" class="panda_visual" type="box" pos="-0.0001 0.0959 -0.044" quat="0.9984796 -0.05512205 0 0" size="0.0405 0.0237 0.0252"/>
                <geom name="link5_v5" class="panda_visual" type="cylinder" fromto="0 0.0158 0 0 0.113 0" size="0.0523"/>
                <geom name="link5_v6" class="panda_visual" type="sphere" pos="0 0.095 0" size="0.0465"/>
                <!-- modified DH of joint6: a=0, d=0, alpha=pi/2 -->
                <body name="link6" pos="0 0 0" axisangle="1 0 0 1.5707963267948966" gravcomp="1">
                  <inertial pos="0.060149 -0.014117 -0.010517" mass="1.666555" fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="joint6" class="panda_wrist" range="-0.0175 3.7525"/>
                  <geom name="link6_c0" class="panda_collision" type="cylinder" fromto="0 0 -0.0148 0 0 0.044" size="0.048"/>
                  <geom name="link6_c1" class="panda_collision" type="cylinder" fromto="0.004 0 0.04 0.004 0 0.0565" size="0.0375"/>
                  <geom name="link6_c2" class="panda_collision" type="cylinder" fromto="0.0255 0 0.04 0.0255 0 0.0565" size="0.0358"/>
                  <geom name="link6_c3" class="panda_collision" type="box" pos="0.0148 -0.0002 0.0482" size="0.0108 0.0354 0.0083"/>
                  <geom name="link6_c4" class="panda_collision" type="cylinder" fromto="0.088 -0.0512 0 0.088 0.064 0" size="0.0441"/>
                  <geom name="link6_c5" class="panda_collision" type="cylinder" fromto="0.08 0.064 0 0.08 0.08 0" size="0.0429"/>
                  <geom name="link6_c6" class="panda_collision" type="box" pos="0.068 0.083 0" size="0.016 0.006 0.0253"/>
                  <geom name="link6_c7" class="panda_collision" type="box" pos="0.0204 0.004 0.0052" size="0.0309 0.05 0.0298"/>
                  <geom name="link6_c8" class="panda_collision" type="box" pos="0.0382 0.0534 0.0082" quat="0.9800666 0 0 0.1986693" size="0.035 0.0154 0.0287"/>
                  <geom name="link6_c9" class="panda_collision" type="box" pos="0.0546 -0.0008 0.0336" size="0.0255 0.0433 0.0137"/>
                  <geom name="link6_c10" class="panda_collision" type="box" pos="0.0665 0.056 0.031" size="0.0085 0.016 0.011"/>
                  <geom name="link6_v0" class="panda_visual" type="cylinder" fromto="0 0 -0.0148 0 0 0.044" size="0.048"/>
                  <geom name="link6_v1" class="panda_visual" type="cylinder" fromto="0.004 0 0.04 0.004 0 0.0565" size="0.0375"/>
                  <geom name="link6_v2" class="panda_visual" type="cylinder" fromto="0.0255 0 0.04 0.0255 0 0.0565" size="0.0358"/>
                  <geom name="link6_v3" class="panda_visual" type="box" pos="0.0148 -0.0002 0.0482" size="0.0108 0.0354 0.0083"/>
                  <geom name="link6_v4" class="panda_visual" type="cylinder" fromto="0.088 -0.0512 0 0.088 0.064 0" size="0.0441"/>
                  <geom name="link6_v5" class="panda_visual" type="cylinder" fromto="0.08 0.064 0 0.08 0.08 0" size="0.0429"/>
                  <geom name="link6_v6" class="panda_visual" type="box" pos="0.068 0.083 0" size="0.016 0.006 0.0253"/>
                  <geom name="link6_v7" class="panda_visual" type="box" pos="0.0204 0.004 0.0052" size="0.0309 0.05 0.0298"/>
                  <geom name="link6_v8" class="panda_visual" type="box" pos="0.0382 0.0534 0.0082" quat="0.9800666 0 0 0.1986693" size="0.035 0.0154 0.0287"/>
                  <geom name="link6_v9" class="panda_visual" type="box" pos="0.0546 -0.0008 0.0336" size="0.0255 0.0433 0.0137"/>
                  <geom name="link6_v10" class="panda_visual" type="box" pos="0.0665 0.056 0.031" size="0.0085 0.016 0.011"/>
                  <!-- modified DH of joint7: a=0.088, d=0, alpha=pi/2 -->
                  <body name="link7" pos="0.088 0 0" axisangle="1 0 0 1.5707963267948966" gravcomp="1">
                    <inertial pos="0.010517 -0.004252 0.061597" mass="0.735522" fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="joint7" class="panda_wrist" range="-2.8973 2.8973"/>
                    <geom name="link7_c0" class="panda_collision" type="cylinder" fromto="0 0 0.052 0 0 0.0983" size="0.0441"/>
                    <geom name="link7_c1" class="panda_collision" type="cylinder" fromto="0 0 0.0978 0 0 0.1068" size="0.032"/>
                    <geom name="link7_c2" class="panda_collision" type="box" pos="0.0159 0.0159 0.0786" quat="0.9238795 0 0 0.3826834" size="0.0226 0.0406 0.0182"/>
                    <geom name="link7_c3" class="panda_collision" type="box" pos="0.0392 0.0392 0.0791" quat="0.9238795 0 0 0.3826834" size="0.0105 0.0352 0.0178"/>
                    <geom name="link7_c4" class="panda_collision" type="box" pos="0.0544 0.0544 0.0831" quat="0.9238795 0 0 0.3826834" size="0.011 0.033 0.0137"/>
                    <geom name="link7_c5" class="panda_collision" type="cylinder" fromto="-0.03 -0.03 0.0857 -0.038 -0.038 0.0857" size="0.0059"/>
                    <geom name="link7_v0" class="panda_visual_dark" type="cylinder" fromto="0 0 0.052 0 0 0.0983" size="0.0441"/>
                    <geom name="link7_v1" class="panda_visual_dark" type="cylinder" fromto="0 0 0.0978 0 0 0.1068" size="0.032"/>
                    <geom name="link7_v2" class="panda_visual_dark" type="box" pos="0.0159 0.0159 0.0786" quat="0.9238795 0 0 0.3826834" size="0.0226 0.0406 0.0182"/>
                    <geom name="link7_v3" class="panda_visual_dark" type="box" pos="0.0392 0.0392 0.0791" quat="0.9238795 0 0 0.3826834" size="0.0105 0.0352 0.0178"/>
                    <geom name="link7_v4" class="panda_visual_dark" type="box" pos="0.0544 0.0544 0.0831" quat="0.9238795 0 0 0.3826834" size="0.011 0.033 0.0137"/>
                    <geom name="link7_v5" class="panda_visual_dark" type="cylinder" fromto="-0.03 -0.03 0.0857 -0.038 -0.038 0.0857" size="0.0059"/>
                    <!-- flange: the link8 frame, 0.107 m along link7 z (modified DH d=0.107), same orientation -->
                    <body name="flange" pos="0 0 0.107">
                      <site name="flange" class="panda_frame"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="actuator1" joint="joint1" class="panda_shoulder" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator2" joint="joint2" class="panda_shoulder" ctrlrange="-1.7628 1.7628"/>
    <position name="actuator3" joint="joint3" class="panda_shoulder" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator4" joint="joint4" class="panda_shoulder" ctrlrange="-3.0718 -0.0698"/>
    <position name="actuator5" joint="joint5" class="panda_wrist" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator6" joint="joint6" class="panda_wrist" ctrlrange="-0.0175 3.7525"/>
    <position name="actuator7" joint="joint7" class="panda_wrist" ctrlrange="-2.8973 2.8973"/>
  </actuator>
</mujoco>
