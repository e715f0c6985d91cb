<?xml version="1.0"?>
<!--
  AQWUA project dialect: the MAVLink common set plus the few messages the hybrid
  air-underwater quadrotor needs and common has no fitting message for.
  Message ids 44000-44099 are reserved for this dialect: outside every id used by
  common.xml and the dialects pymavlink ships (ardupilotmega's ICAROUS messages hold
  42000-42001, so a log of this dialect opened with ardupilotmega decodes nothing wrongly).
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
    <enum name="AQWUA_HIL_FRESH" bitmask="true">
      <description>Which samples of an AQWUA_HIL_COMPACT frame are fresh (sampled at its tick); the others are to be ignored.</description>
      <entry value="1" name="AQWUA_HIL_FRESH_IMU">
        <description>gyro and accel.</description>
      </entry>
      <entry value="2" name="AQWUA_HIL_FRESH_ODOMETRY">
        <description>position and velocity.</description>
      </entry>
      <entry value="4" name="AQWUA_HIL_FRESH_DEPTH">
        <description>depth.</description>
      </entry>
      <entry value="8" name="AQWUA_HIL_FRESH_BATTERY">
        <description>voltage and current.</description>
      </entry>
    </enum>
    <enum name="AQWUA_HIL_COMMAND_KIND">
      <description>Commands of the processor-in-the-loop link (AQWUA_HIL_COMMAND).</description>
      <entry value="1" name="AQWUA_HIL_COMMAND_START">
        <description>Start a fresh, disarmed flight stack with the water surface at water_level.</description>
      </entry>
      <entry value="2" name="AQWUA_HIL_COMMAND_ARM">
        <description>Arm and hold the estimated position.</description>
      </entry>
      <entry value="3" name="AQWUA_HIL_COMMAND_DISARM">
        <description>Stop the rotors.</description>
      </entry>
      <entry value="4" name="AQWUA_HIL_COMMAND_HOLD">
        <description>Hold position target.</description>
      </entry>
      <entry value="5" name="AQWUA_HIL_COMMAND_FLY_TO">
        <description>Fly the stop-stop maneuver from the hold position to target.</description>
      </entry>
    </enum>
    <enum name="AQWUA_HIL_COMMAND_RESULT">
      <description>Outcome of an AQWUA_HIL_COMMAND, reported in the next AQWUA_HIL_ACTUATORS.</description>
      <entry value="0" name="AQWUA_HIL_COMMAND_RESULT_NONE">
        <description>No command since the previous AQWUA_HIL_ACTUATORS.</description>
      </entry>
      <entry value="1" name="AQWUA_HIL_COMMAND_RESULT_ACCEPTED">
        <description>Executed.</description>
      </entry>
      <entry value="2" name="AQWUA_HIL_COMMAND_RESULT_ESTIMATOR_NOT_READY">
        <description>Refused: the estimator has no valid state yet.</description>
      </entry>
      <entry value="3" name="AQWUA_HIL_COMMAND_RESULT_NOT_ARMED">
        <description>Refused: the vehicle must be armed first.</description>
      </entry>
      <entry value="4" name="AQWUA_HIL_COMMAND_RESULT_INVALID">
        <description>Refused: a coordinate was not finite, or the command is unknown.</description>
      </entry>
      <entry value="5" name="AQWUA_HIL_COMMAND_RESULT_FAILED">
        <description>Refused: the stack could not be started or the trajectory not generated.</description>
      </entry>
      <entry value="6" name="AQWUA_HIL_COMMAND_RESULT_NOT_STARTED">
        <description>Refused: no AQWUA_HIL_COMMAND_START was received yet.</description>
      </entry>
    </enum>
    <enum name="AQWUA_RANGE_REQUEST_KIND">
      <description>Reading asked for in an AQWUA_RANGE_REQUEST.</description>
      <entry value="1" name="AQWUA_RANGE_REQUEST_SWEEP">
        <description>A sweep of the 26-ray array at voxel `origin` (the node being passed), answered with AQWUA_RANGE_SCAN.</description>
      </entry>
      <entry value="2" name="AQWUA_RANGE_REQUEST_PROBE">
        <description>The pointed rangefinder along the straight line from the centre of voxel `origin` to the centre of voxel `to`, answered with AQWUA_RANGE_PROBE.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="44000" name="AQWUA_RANGE_SCAN">
      <description>One sweep of the 26-ray range sensor array (paper Section III-C: 45 degree steps in azimuth and elevation, the 26 neighbour directions of a voxel), in the fixed ray order of the array. Rays stop on obstacles and at the water surface.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (time since system boot).</field>
      <field type="float[26]" name="ranges" units="m">Distance from the sensor to where each ray stopped.</field>
      <field type="uint32_t" name="hit_mask">Bit i set: ray i stopped on an obstacle. Clear: it reached its maximum range or the water surface.</field>
    </message>
    <message id="44001" name="AQWUA_DEPTH">
      <description>Depth below the water surface from the water pressure sensor. A separate sensor from the air barometer of HIL_SENSOR.abs_pressure (different range and resolution), reported already converted to depth so that both sides agree on water density and surface pressure.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (time since system boot).</field>
      <field type="float" name="depth" units="m">Depth below the water surface, positive down; 0 in air.</field>
    </message>
    <message id="44002" name="AQWUA_PLANNER_STATUS">
      <description>Medium and planner status for the ground station.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot).</field>
      <field type="uint8_t" name="medium" enum="AQWUA_MEDIUM">Medium the vehicle is in.</field>
      <field type="uint8_t" name="planner_state" enum="AQWUA_PLANNER_STATE">Planner state.</field>
      <field type="float" name="remaining_energy" units="J">Estimated energy of the remaining planned path (the planner's cost), NaN when unknown.</field>
      <field type="float" name="remaining_length" units="m">Length of the remaining planned path, NaN when unknown.</field>
      <extensions/>
      <field type="uint32_t" name="replans">Re-plans of the mission so far (the mission logic's count).</field>
    </message>
    <message id="44003" name="AQWUA_POWER">
      <description>Battery power monitor reading for hardware/software-in-the-loop (HIL_SENSOR has no battery fields). Sent by the simulator before the HIL_SENSOR of the same tick.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (time since system boot).</field>
      <field type="float" name="voltage" units="V">Bus voltage.</field>
      <field type="float" name="current" units="A">Total current of the four motors.</field>
    </message>
    <message id="44004" name="AQWUA_HIL_COMPACT">
      <description>Processor-in-the-loop sensor sample, simulator to firmware, sized for a slow UART (about 50 bytes on the wire). The firmware runs `ticks` base ticks on it: the IMU sample is held for every one of them, the other fresh samples are delivered on the first. Integer fields saturate at their range.</description>
      <field type="uint32_t" name="tick">Index of the first base tick this sample is for (lockstep check; time = tick / base rate).</field>
      <field type="float" name="depth" units="m">Depth below the water surface, positive down.</field>
      <field type="int16_t[3]" name="gyro">Body angular rate, FRD, in units of 0.5 mrad/s (range +-16.4 rad/s).</field>
      <field type="int16_t[3]" name="accel">Body specific force, FRD, in units of 2 mm/s^2 (range +-65.5 m/s^2).</field>
      <field type="int16_t[3]" name="position" units="mm">Odometry position, inertial frame (range +-32.767 m).</field>
      <field type="int16_t[3]" name="velocity" units="mm/s">Odometry velocity, inertial frame.</field>
      <field type="uint16_t" name="voltage" units="mV">Battery bus voltage.</field>
      <field type="uint16_t" name="current" units="cA">Total motor current.</field>
      <field type="uint8_t" name="fresh" enum="AQWUA_HIL_FRESH" display="bitmask">Which samples are fresh.</field>
      <field type="uint8_t" name="ticks">Base ticks to run on this sample (1 to 20).</field>
    </message>
    <message id="44005" name="AQWUA_HIL_COMMAND">
      <description>Processor-in-the-loop command, simulator to firmware, applied before the next AQWUA_HIL_COMPACT; answered in the next AQWUA_HIL_ACTUATORS.</description>
      <field type="float[3]" name="target" units="m">Target position for HOLD and FLY_TO.</field>
      <field type="float" name="water_level" units="m">h of the water surface for START.</field>
      <field type="uint8_t" name="command" enum="AQWUA_HIL_COMMAND_KIND">Command.</field>
    </message>
    <message id="44006" name="AQWUA_HIL_ACTUATORS">
      <description>Processor-in-the-loop answer, firmware to simulator, to one AQWUA_HIL_COMPACT: the rotor commands of every base tick run on it and the stack's state after the last one.</description>
      <field type="uint32_t" name="tick">Index of the first base tick of the batch.</field>
      <field type="float[4]" name="attitude">Estimated attitude quaternion, body to inertial (w, x, y, z).</field>
      <field type="float[3]" name="position" units="m">Estimated position, inertial frame.</field>
      <field type="uint16_t[80]" name="rotor_speed">Commanded rotor speeds in units of 0.02 rad/s, four per tick in the rotor order of the vehicle, `ticks` ticks; 0 while disarmed.</field>
      <field type="uint8_t" name="ticks">Base ticks run.</field>
      <field type="uint8_t" name="mode">Flight mode after the batch: 0 disarmed, 1 hold, 2 trajectory.</field>
      <field type="uint8_t" name="trajectory_complete">1 once the current trajectory has reached its end.</field>
      <field type="uint8_t" name="command_result" enum="AQWUA_HIL_COMMAND_RESULT">Outcome of the commands received since the previous answer: ACCEPTED if every one was, else the first refusal.</field>
      <extensions/>
      <field type="uint32_t" name="timed_ticks">Base ticks timed since START (every tick run).</field>
      <field type="uint32_t" name="tick_worst">Worst base tick since START, emulated instructions (QEMU -icount shift=0; firmware::timing converts to cycles).</field>
      <field type="uint32_t" name="tick_p99">99th percentile of the base ticks since START, instructions (upper edge of its histogram bin).</field>
      <field type="uint64_t" name="tick_sum">Sum of every base tick since START, instructions (the mean is tick_sum / timed_ticks).</field>
      <field type="uint32_t" name="tick_overruns">Base ticks since START over the control chain's budget (250 us at 168 MHz at the fixed conversion).</field>
      <field type="uint32_t" name="tick_missed">Base ticks since START over the whole 1 ms tick at the fixed conversion.</field>
      <field type="uint32_t" name="commander_worst">Worst commander call between ticks since START (a command other than START, or following the goal after a batch), instructions.</field>
    </message>
    <message id="44007" name="AQWUA_RANGE_REQUEST">
      <description>Firmware to simulator (or to the range sensor driver): the mission logic needs a range reading (paper Section III-C: the array sweep at each node reached, the pointed rangefinder along the edge about to be flown). Answered before the HIL_SENSOR of a later tick: a sweep with AQWUA_RANGE_SCAN, a probe with AQWUA_RANGE_PROBE of the same seq. Resent with the same seq while unanswered.</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the tick that asked (time since system boot).</field>
      <field type="int16_t[3]" name="origin">Voxel (i, j, k) of the map grid the reading is taken from (named `origin`, not `from`, a Python keyword that breaks pymavlink's generated module).</field>
      <field type="int16_t[3]" name="to">Probe: voxel the rangefinder points at. Sweep: equal to origin.</field>
      <field type="uint16_t" name="seq">Request number, wrapping.</field>
      <field type="uint8_t" name="kind" enum="AQWUA_RANGE_REQUEST_KIND">Reading asked for.</field>
    </message>
    <message id="44008" name="AQWUA_RANGE_PROBE">
      <description>Simulator (or range sensor driver) to firmware: the pointed rangefinder's answer to an AQWUA_RANGE_REQUEST of kind PROBE, in the map's voxel grid: the first voxel along the line (its supercover, paper Section III-A) in which the beam met rock, if any.</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the tick the answer goes with (time since system boot).</field>
      <field type="int16_t[3]" name="origin">Voxel the probe was taken from (as requested).</field>
      <field type="int16_t[3]" name="to">Voxel the probe pointed at (as requested).</field>
      <field type="int16_t[3]" name="obstacle">First rock voxel along the line; meaningless when hit is 0.</field>
      <field type="uint16_t" name="seq">seq of the request answered.</field>
      <field type="uint8_t" name="hit">1: the beam met rock at obstacle before reaching to. 0: the line is clear.</field>
    </message>
  </messages>
</mavlink>
