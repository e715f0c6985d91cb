<?xml version="1.0"?>
<!--
  AQWUA project dialect: the MAVLink common set plus the few messages the hybrid
  air-underwater quadrotor needs and common has no fitting message for.
  Message ids 42000-42009 are reserved for this dialect (outside every id range
  allocated in common.xml and the upstream dialects).
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>42</dialect>
  <enums>
    <enum name="AQWUA_MEDIUM">
      <description>Medium the vehicle is in (paper Section II: air, water and the transition zone at the surface).</description>
      <entry value="0" name="AQWUA_MEDIUM_AIR">
        <description>Fully in air.</description>
      </entry>
      <entry value="1" name="AQWUA_MEDIUM_TRANSITION">
        <description>Within the transition zone around the water surface.</description>
      </entry>
      <entry value="2" name="AQWUA_MEDIUM_WATER">
        <description>Fully submerged.</description>
      </entry>
    </enum>
    <enum name="AQWUA_PLANNER_STATE">
      <description>State of the onboard motion planner (paper Section III).</description>
      <entry value="0" name="AQWUA_PLANNER_STATE_IDLE">
        <description>No goal.</description>
      </entry>
      <entry value="1" name="AQWUA_PLANNER_STATE_PLANNING">
        <description>Searching a path to the goal.</description>
      </entry>
      <entry value="2" name="AQWUA_PLANNER_STATE_FOLLOWING">
        <description>Following a planned path.</description>
      </entry>
      <entry value="3" name="AQWUA_PLANNER_STATE_NO_PATH">
        <description>No collision-free path to the goal is known.</description>
      </entry>
      <entry value="4" name="AQWUA_PLANNER_STATE_GOAL_REACHED">
        <description>The goal was reached.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="42000" name="AQWUA_RANGE_SCAN">
      <description>One sweep of the 26-ray range sensor array (paper Section III-C: 45 degree steps in azimuth and elevation, the 26 neighbour directions of a voxel), in the fixed ray order of the array. Rays stop on obstacles and at the water surface.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (time since system boot).</field>
      <field type="float[26]" name="ranges" units="m">Distance from the sensor to where each ray stopped.</field>
      <field type="uint32_t" name="hit_mask">Bit i set: ray i stopped on an obstacle. Clear: it reached its maximum range or the water surface.</field>
    </message>
    <message id="42001" name="AQWUA_DEPTH">
      <description>Depth below the water surface from the water pressure sensor. A separate sensor from the air barometer of HIL_SENSOR.abs_pressure (different range and resolution), reported already converted to depth so that both sides agree on water density and surface pressure.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (time since system boot).</field>
      <field type="float" name="depth" units="m">Depth below the water surface, positive down; 0 in air.</field>
    </message>
    <message id="42002" name="AQWUA_PLANNER_STATUS">
      <description>Medium and planner status for the ground station.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot).</field>
      <field type="uint8_t" name="medium" enum="AQWUA_MEDIUM">Medium the vehicle is in.</field>
      <field type="uint8_t" name="planner_state" enum="AQWUA_PLANNER_STATE">Planner state.</field>
      <field type="float" name="remaining_energy" units="J">Estimated energy of the remaining planned path (the planner's cost), NaN when unknown.</field>
      <field type="float" name="remaining_length" units="m">Length of the remaining planned path, NaN when unknown.</field>
    </message>
    <message id="42003" name="AQWUA_POWER">
      <description>Battery power monitor reading for hardware/software-in-the-loop (HIL_SENSOR has no battery fields). Sent by the simulator before the HIL_SENSOR of the same tick.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (time since system boot).</field>
      <field type="float" name="voltage" units="V">Bus voltage.</field>
      <field type="float" name="current" units="A">Total current of the four motors.</field>
    </message>
  </messages>
</mavlink>
