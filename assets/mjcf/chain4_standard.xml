<mujoco model="stick_mj_chain4_standard">
  <compiler angle="radian" />

  <option integrator="implicitfast" />

  <visual>
    <global offwidth="1280" offheight="720" />
    <quality shadowsize="0" />
  </visual>

  <asset>
    <texture type="skybox" colorspace="auto" name="sky" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.1 0.15 0.25" width="256" height="1536" />
    <texture type="2d" colorspace="auto" name="wall" builtin="checker" rgb1="0.82 0.78 0.72" rgb2="0.74 0.7 0.64" width="256" height="256" />
    <material name="wall" texture="wall" texrepeat="2 2" texuniform="true" />
    <material name="link" specular="0.3" rgba="0.2 0.45 0.8 1" />
    <material name="hand" specular="0.3" rgba="0.9 0.5 0.2 1" />
    <material name="hold" specular="0.2" rgba="0.25 0.6 0.3 1" />
  </asset>

  <worldbody>
    <geom name="wall" size="4.8 3.751057 0.5" pos="0.0 0.0 0.5244715" quat="0.7071067811865476 0.7071067811865475 0.0 0.0" type="plane" contype="0" conaffinity="0" material="wall" />
    <geom name="floor" size="4.8 0.06 0.01" pos="0.0 -0.03 -1.761057" type="box" contype="0" conaffinity="0" rgba="0.35 0.3 0.25 1" />
    <camera name="route" quat="0.7071067811865476 0.7071067811865475 0.0 0.0" pos="0.0 -4.587926341317267 0.5244715" />
    <light name="key" castshadow="false" pos="0 -4.52793 5.0524" dir="0.229416 0.688247 -0.688247" specular="0.2 0.2 0.2" type="directional" />
    <light name="fill" castshadow="false" pos="0 -4.52793 0.524471" dir="-0.282216 0.940721 0.188144" diffuse="0.3 0.3 0.3" specular="0 0 0" type="directional" />
    <body name="hand/left_hand" pos="0.0 -0.06 0.0">
      <inertial pos="0.0 0.0 0.0" mass="0.05" diaginertia="1.2500000000000006e-05 1.2500000000000006e-05 1.2500000000000006e-05" />
      <joint name="root/x" type="slide" axis="1 0 0" />
      <joint name="root/z" type="slide" />
      <joint name="root/rot" axis="0 -1 0" />
      <geom name="hand/left_hand" size="0.025" contype="0" conaffinity="0" material="hand" />
      <site name="left_hand" size="0.0125" group="3" rgba="1 0.9 0.2 1" />
      <camera name="track" quat="0.7071067811865476 0.7071067811865475 0.0 0.0" pos="0.4 -2.4000000000000004 0.0" mode="trackcom" />
      <body name="body/link0">
        <inertial pos="0.1 0.0 0.0" mass="0.4" diaginertia="4.5e-05 0.0013558333333333337 0.0013558333333333337" />
        <joint name="wrist/left_hand" armature="0.002" axis="0 -1 0" />
        <geom name="body/link0" size="0.015 0.1" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 -0.7071067811865475 0.0" type="capsule" contype="0" conaffinity="0" material="link" />
        <body name="body/link1" pos="0.2 0.0 0.0">
          <inertial pos="0.1 0.0 0.0" mass="0.4" diaginertia="4.5e-05 0.0013558333333333337 0.0013558333333333337" />
          <joint name="body/q1" range="0.0 1.5707963267948966" armature="0.002" axis="0 -1 0" limited="true" />
          <geom name="body/link1" size="0.015 0.1" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 -0.7071067811865475 0.0" type="capsule" contype="0" conaffinity="0" material="link" />
          <body name="body/link2" pos="0.2 0.0 0.0">
            <inertial pos="0.1 0.0 0.0" mass="0.4" diaginertia="4.5e-05 0.0013558333333333337 0.0013558333333333337" />
            <joint name="body/q2" range="-1.5707963267948966 3.141592653589793" armature="0.002" axis="0 -1 0" limited="true" />
            <geom name="body/link2" size="0.015 0.1" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 -0.7071067811865475 0.0" type="capsule" contype="0" conaffinity="0" material="link" />
            <body name="body/link3" pos="0.2 0.0 0.0">
              <inertial pos="0.1 0.0 0.0" mass="0.4" diaginertia="4.5e-05 0.0013558333333333337 0.0013558333333333337" />
              <joint name="body/q3" range="0.0 1.5707963267948966" armature="0.002" axis="0 -1 0" limited="true" />
              <geom name="body/link3" size="0.015 0.1" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 -0.7071067811865475 0.0" type="capsule" contype="0" conaffinity="0" material="link" />
              <body name="hand/right_hand" pos="0.2 0.0 0.0">
                <inertial pos="0.0 0.0 0.0" mass="0.05" diaginertia="1.2500000000000006e-05 1.2500000000000006e-05 1.2500000000000006e-05" />
                <joint name="wrist/right_hand" armature="0.002" axis="0 -1 0" />
                <geom name="hand/right_hand" size="0.025" contype="0" conaffinity="0" material="hand" />
                <site name="right_hand" size="0.0125" group="3" rgba="1 0.9 0.2 1" />
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="hold/start" pos="0.0 -0.06 -0.1">
      <geom name="hold/start" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/start" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/o" pos="0.0 -0.06 0.0">
      <geom name="hold/o" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/o" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left1" pos="-0.190983 -0.06 0.587785">
      <geom name="hold/left1" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left1" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left2" pos="-0.690983 -0.06 0.951057">
      <geom name="hold/left2" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left2" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left3" pos="-1.309017 -0.06 0.951057">
      <geom name="hold/left3" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left3" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left4" pos="-1.809017 -0.06 0.587785">
      <geom name="hold/left4" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left4" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left5" pos="-2.0 -0.06 0.0">
      <geom name="hold/left5" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left5" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left6" pos="-1.809017 -0.06 -0.587785">
      <geom name="hold/left6" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left6" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left7" pos="-1.309017 -0.06 -0.951057">
      <geom name="hold/left7" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left7" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left8" pos="-0.690983 -0.06 -0.951057">
      <geom name="hold/left8" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left8" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/left9" pos="-0.190983 -0.06 -0.587785">
      <geom name="hold/left9" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/left9" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/right1" pos="0.146447 -0.06 0.353553">
      <geom name="hold/right1" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/right1" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/right2" pos="0.5 -0.06 0.5">
      <geom name="hold/right2" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/right2" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/right3" pos="0.853553 -0.06 0.353553">
      <geom name="hold/right3" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/right3" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/right4" pos="1.0 -0.06 -0.0">
      <geom name="hold/right4" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/right4" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/right5" pos="0.853553 -0.06 -0.353553">
      <geom name="hold/right5" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/right5" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/right6" pos="0.5 -0.06 -0.5">
      <geom name="hold/right6" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/right6" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/right7" pos="0.146447 -0.06 -0.353553">
      <geom name="hold/right7" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/right7" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_0_1" pos="0.0 -0.06 0.5">
      <geom name="hold/square_0_1" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_0_1" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_0_2" pos="0.0 -0.06 1.0">
      <geom name="hold/square_0_2" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_0_2" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_0_3" pos="0.0 -0.06 1.5">
      <geom name="hold/square_0_3" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_0_3" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_0_4" pos="0.0 -0.06 2.0">
      <geom name="hold/square_0_4" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_0_4" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_1_4" pos="0.5 -0.06 2.0">
      <geom name="hold/square_1_4" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_1_4" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_2_4" pos="1.0 -0.06 2.0">
      <geom name="hold/square_2_4" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_2_4" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_3_4" pos="1.5 -0.06 2.0">
      <geom name="hold/square_3_4" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_3_4" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_4_4" pos="2.0 -0.06 2.0">
      <geom name="hold/square_4_4" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_4_4" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_4_3" pos="2.0 -0.06 1.5">
      <geom name="hold/square_4_3" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_4_3" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_4_2" pos="2.0 -0.06 1.0">
      <geom name="hold/square_4_2" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_4_2" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_4_1" pos="2.0 -0.06 0.5">
      <geom name="hold/square_4_1" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_4_1" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_4_0" pos="2.0 -0.06 0.0">
      <geom name="hold/square_4_0" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_4_0" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_3_0" pos="1.5 -0.06 0.0">
      <geom name="hold/square_3_0" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_3_0" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_2_0" pos="1.0 -0.06 0.0">
      <geom name="hold/square_2_0" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_2_0" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
    <body name="hold/square_1_0" pos="0.5 -0.06 0.0">
      <geom name="hold/square_1_0" size="0.03 0.034499999999999996" pos="0.0 0.0255 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="capsule" contype="0" conaffinity="0" material="hold" />
      <site name="hold/square_1_0" size="0.015" group="3" rgba="0.2 0.9 0.3 1" />
    </body>
  </worldbody>

  <equality>
    <weld name="grip/left_hand/start" body1="hand/left_hand" body2="hold/start" active="true" solref="0.005" solimp="0.95 0.99" relpose="0.0 0.0 0.0 1.0 0.0 0.0 0.0" />
    <weld name="grip/left_hand/o" body1="hand/left_hand" body2="hold/o" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left1" body1="hand/left_hand" body2="hold/left1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left2" body1="hand/left_hand" body2="hold/left2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left3" body1="hand/left_hand" body2="hold/left3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left4" body1="hand/left_hand" body2="hold/left4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left5" body1="hand/left_hand" body2="hold/left5" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left6" body1="hand/left_hand" body2="hold/left6" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left7" body1="hand/left_hand" body2="hold/left7" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left8" body1="hand/left_hand" body2="hold/left8" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/left9" body1="hand/left_hand" body2="hold/left9" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/right1" body1="hand/left_hand" body2="hold/right1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/right2" body1="hand/left_hand" body2="hold/right2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/right3" body1="hand/left_hand" body2="hold/right3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/right4" body1="hand/left_hand" body2="hold/right4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/right5" body1="hand/left_hand" body2="hold/right5" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/right6" body1="hand/left_hand" body2="hold/right6" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/right7" body1="hand/left_hand" body2="hold/right7" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_0_1" body1="hand/left_hand" body2="hold/square_0_1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_0_2" body1="hand/left_hand" body2="hold/square_0_2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_0_3" body1="hand/left_hand" body2="hold/square_0_3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_0_4" body1="hand/left_hand" body2="hold/square_0_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_1_4" body1="hand/left_hand" body2="hold/square_1_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_2_4" body1="hand/left_hand" body2="hold/square_2_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_3_4" body1="hand/left_hand" body2="hold/square_3_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_4_4" body1="hand/left_hand" body2="hold/square_4_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_4_3" body1="hand/left_hand" body2="hold/square_4_3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_4_2" body1="hand/left_hand" body2="hold/square_4_2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_4_1" body1="hand/left_hand" body2="hold/square_4_1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_4_0" body1="hand/left_hand" body2="hold/square_4_0" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_3_0" body1="hand/left_hand" body2="hold/square_3_0" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_2_0" body1="hand/left_hand" body2="hold/square_2_0" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/left_hand/square_1_0" body1="hand/left_hand" body2="hold/square_1_0" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/start" body1="hand/right_hand" body2="hold/start" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/o" body1="hand/right_hand" body2="hold/o" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left1" body1="hand/right_hand" body2="hold/left1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left2" body1="hand/right_hand" body2="hold/left2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left3" body1="hand/right_hand" body2="hold/left3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left4" body1="hand/right_hand" body2="hold/left4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left5" body1="hand/right_hand" body2="hold/left5" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left6" body1="hand/right_hand" body2="hold/left6" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left7" body1="hand/right_hand" body2="hold/left7" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left8" body1="hand/right_hand" body2="hold/left8" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/left9" body1="hand/right_hand" body2="hold/left9" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/right1" body1="hand/right_hand" body2="hold/right1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/right2" body1="hand/right_hand" body2="hold/right2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/right3" body1="hand/right_hand" body2="hold/right3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/right4" body1="hand/right_hand" body2="hold/right4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/right5" body1="hand/right_hand" body2="hold/right5" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/right6" body1="hand/right_hand" body2="hold/right6" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/right7" body1="hand/right_hand" body2="hold/right7" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_0_1" body1="hand/right_hand" body2="hold/square_0_1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_0_2" body1="hand/right_hand" body2="hold/square_0_2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_0_3" body1="hand/right_hand" body2="hold/square_0_3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_0_4" body1="hand/right_hand" body2="hold/square_0_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_1_4" body1="hand/right_hand" body2="hold/square_1_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_2_4" body1="hand/right_hand" body2="hold/square_2_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_3_4" body1="hand/right_hand" body2="hold/square_3_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_4_4" body1="hand/right_hand" body2="hold/square_4_4" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_4_3" body1="hand/right_hand" body2="hold/square_4_3" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_4_2" body1="hand/right_hand" body2="hold/square_4_2" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_4_1" body1="hand/right_hand" body2="hold/square_4_1" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_4_0" body1="hand/right_hand" body2="hold/square_4_0" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_3_0" body1="hand/right_hand" body2="hold/square_3_0" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_2_0" body1="hand/right_hand" body2="hold/square_2_0" active="false" solref="0.005" solimp="0.95 0.99" />
    <weld name="grip/right_hand/square_1_0" body1="hand/right_hand" body2="hold/square_1_0" active="false" solref="0.005" solimp="0.95 0.99" />
  </equality>

  <actuator>
    <general name="wrist/left_hand" joint="wrist/left_hand" ctrllimited="false" forcelimited="true" forcerange="-30.0 30.0" input="pos" biastype="affine" gainprm="400.0" biasprm="0.0 -400.0 -10.0" />
    <general name="body/q1" joint="body/q1" ctrlrange="0.0 1.5707963267948966" ctrllimited="true" forcelimited="true" forcerange="-30.0 30.0" input="pos" biastype="affine" gainprm="400.0" biasprm="0.0 -400.0 -10.0" />
    <general name="body/q2" joint="body/q2" ctrlrange="-1.5707963267948966 3.141592653589793" ctrllimited="true" forcelimited="true" forcerange="-30.0 30.0" input="pos" biastype="affine" gainprm="400.0" biasprm="0.0 -400.0 -10.0" />
    <general name="body/q3" joint="body/q3" ctrlrange="0.0 1.5707963267948966" ctrllimited="true" forcelimited="true" forcerange="-30.0 30.0" input="pos" biastype="affine" gainprm="400.0" biasprm="0.0 -400.0 -10.0" />
    <general name="wrist/right_hand" joint="wrist/right_hand" ctrllimited="false" forcelimited="true" forcerange="-30.0 30.0" input="pos" biastype="affine" gainprm="400.0" biasprm="0.0 -400.0 -10.0" />
  </actuator>

  <keyframe>
    <key name="start" qpos="0.0 -0.1 0.0 -1.5707963267948966 0.0 0.0 0.0 1.5707963267948966" ctrl="-1.5707963267948966 0.0 0.0 0.0 1.5707963267948966" />
  </keyframe>
</mujoco>
