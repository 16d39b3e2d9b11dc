<?xml version="1.0"?>
<!-- JEM-RMS (joints j1-j6) carrying the Small Fine Arm (j7-j12). Every per-link number is an
     estimate built from public whole-arm totals; docs/model.md gives the basis of each.
     Frames at q = 0 are parallel to the base: x along the outstretched arm, z the mounting-
     surface normal (shoulder-yaw axis). Pitch axes point along -y (elbow-up at the paper's q0).
     Link inertias are about the CoM in the child-link frame (solid cylinders along the link);
     the visuals are those cylinders (display only, no collision geometry: no contacts).
     Limits: j1-j6 are the Shuttle RMS figures (stand-ins, no JEM-RMS table is public); the SFA
     limits (j7-j12) are placeholders. Joint stiffness and damping are plant parameters
     (PlantParams, the paper's section 5.1), not URDF data. -->
<robot name="jem_rms_sfa">
  <link name="jem_base"/>
  <joint name="j1" type="revolute">
    <parent link="jem_base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0962" upper="3.0962" effort="1570" velocity="0.03997"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <mass value="150"/>
      <inertia ixx="3.88" ixy="0" ixz="0" iyy="3.88" iyz="0" izz="4.69"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.25" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.35" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="2.485" effort="1570" velocity="0.03997"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="2.05 0 0" rpy="0 0 0"/>
      <mass value="190"/>
      <inertia ixx="3.08" ixy="0" ixz="0" iyy="267.7" iyz="0" izz="267.7"/>
    </inertial>
    <visual>
      <origin xyz="2.05 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.18" length="4.1"/></geometry>
    </visual>
  </link>
  <joint name="j3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="4.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.75064" upper="0.0" effort="1074" velocity="0.0560"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="2.1 0 0" rpy="0 0 0"/>
      <mass value="170"/>
      <inertia ixx="2.75" ixy="0" ixz="0" iyy="251.3" iyz="0" izz="251.3"/>
    </inertial>
    <visual>
      <origin xyz="2.1 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.18" length="4.2"/></geometry>
    </visual>
  </link>
  <joint name="j4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="4.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0316" upper="2.0316" effort="470" velocity="0.0831"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="60"/>
      <inertia ixx="1.2" ixy="0" ixz="0" iyy="1.21" iyz="0" izz="1.21"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.2" length="0.35"/></geometry>
    </visual>
  </link>
  <joint name="j5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0316" upper="2.0316" effort="470" velocity="0.0831"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0.225 0 0" rpy="0 0 0"/>
      <mass value="60"/>
      <inertia ixx="1.2" ixy="0" ixz="0" iyy="1.61" iyz="0" izz="1.61"/>
    </inertial>
    <visual>
      <origin xyz="0.225 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.2" length="0.45"/></geometry>
    </visual>
  </link>
  <joint name="j6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-7.714" upper="7.714" effort="470" velocity="0.0831"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0.44 0 0.02" rpy="0 0 0"/>
      <mass value="180"/>
      <inertia ixx="4.36" ixy="0" ixz="0" iyy="10.6" iyz="0" izz="10.6"/>
    </inertial>
    <visual>
      <origin xyz="0.375 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.22" length="0.75"/></geometry>
    </visual>
  </link>
  <joint name="j7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.75 0.1 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="100" velocity="0.5"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0.075 0 0" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.15" ixy="0" ixz="0" iyy="0.131" iyz="0" izz="0.131"/>
    </inertial>
    <visual>
      <origin xyz="0.075 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.1" length="0.15"/></geometry>
    </visual>
  </link>
  <joint name="j8" type="revolute">
    <parent link="link7"/>
    <child link="link8"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="100" velocity="0.5"/>
  </joint>
  <link name="link8">
    <inertial>
      <origin xyz="0.275 0 0" rpy="0 0 0"/>
      <mass value="35"/>
      <inertia ixx="0.112" ixy="0" ixz="0" iyy="0.938" iyz="0" izz="0.938"/>
    </inertial>
    <visual>
      <origin xyz="0.275 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.08" length="0.55"/></geometry>
    </visual>
  </link>
  <joint name="j9" type="revolute">
    <parent link="link8"/>
    <child link="link9"/>
    <origin xyz="0.55 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="100" velocity="0.5"/>
  </joint>
  <link name="link9">
    <inertial>
      <origin xyz="0.275 0 0" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.096" ixy="0" ixz="0" iyy="0.804" iyz="0" izz="0.804"/>
    </inertial>
    <visual>
      <origin xyz="0.275 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.08" length="0.55"/></geometry>
    </visual>
  </link>
  <joint name="j10" type="revolute">
    <parent link="link9"/>
    <child link="link10"/>
    <origin xyz="0.55 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="100" velocity="0.5"/>
  </joint>
  <link name="link10">
    <inertial>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.064" ixy="0" ixz="0" iyy="0.056" iyz="0" izz="0.056"/>
    </inertial>
    <visual>
      <origin xyz="0.06 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.08" length="0.12"/></geometry>
    </visual>
  </link>
  <joint name="j11" type="revolute">
    <parent link="link10"/>
    <child link="link11"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141593" upper="3.141593" effort="100" velocity="0.5"/>
  </joint>
  <link name="link11">
    <inertial>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.048" ixy="0" ixz="0" iyy="0.042" iyz="0" izz="0.042"/>
    </inertial>
    <visual>
      <origin xyz="0.06 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.08" length="0.12"/></geometry>
    </visual>
  </link>
  <joint name="j12" type="revolute">
    <parent link="link11"/>
    <child link="link12"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="100" velocity="0.5"/>
  </joint>
  <link name="link12">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.15" ixy="0" ixz="0" iyy="0.231" iyz="0" izz="0.231"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.1" length="0.25"/></geometry>
    </visual>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link12"/>
    <child link="tool"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
