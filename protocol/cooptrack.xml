<?xml version="1.0"?>
<!--
  cooptrack MAVLink dialect: cooperative multi-UAV target tracking.

  Vendored includes: ardupilotmega.xml and every file it includes (common.xml, standard.xml,
  minimal.xml, uAvionix.xml, icarous.xml, loweheiser.xml, cubepilot.xml, csAirLink.xml) are
  unmodified copies of pymavlink 2.4.50's pymavlink/dialects/v20/*.xml, placed beside this file
  because mavgen resolves <include> relative to the including file. Regenerate the Python module
  with `python -m protocol.generate` (offline; writes protocol/_generated/cooptrack.py).

  Private message ids 61000-61999 (unallocated in mavlink's all.xml). Ids above 255 exist only in
  MAVLink 2, so the fields of a message's first release are all in the base message. A field added
  later is an extension (TRACKER_STATUS's gimbal fields, cooptrack 0.3.0): the CRC_EXTRA stays, so
  older tlogs and peers still decode, and a zero extension is not even on the wire.
  Positions are WGS-84 degE7 like GLOBAL_POSITION_INT; local "north/east" are metres in the NED
  frame about the scenario origin. Time stamps are the sender's (simulated) time since boot.
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <enums>
    <enum name="COOPTRACK_MODE">
      <description>Tracker operating mode (the paper's Method 1 and Method 2).</description>
      <entry value="0" name="COOPTRACK_MODE_INDEPENDENT">
        <description>Method 1: the tracker uses only its own vehicle's detections; team link off.</description>
      </entry>
      <entry value="1" name="COOPTRACK_MODE_COOPERATIVE">
        <description>Method 2: the tracker shares and fuses estimates and deconflicts path and gimbal plans.</description>
      </entry>
      <entry value="2" name="COOPTRACK_MODE_CUSTODY">
        <description>The custody method (beyond the paper): the tracker shares and fuses estimates as in Method 2, the team allocates each target to one UAV from CUSTODY_BID messages, and each UAV flies to where it sees the targets of its own group that have gone unseen longest; the gimbal is chosen as in Method 2.</description>
      </entry>
    </enum>
    <enum name="COOPTRACK_ESTIMATE_FLAGS" bitmask="true">
      <description>Properties of a shared target estimate.</description>
      <entry value="1" name="COOPTRACK_ESTIMATE_FLAGS_OWN_OBSERVATION">
        <description>The estimate includes the sender's own camera observations.</description>
      </entry>
      <entry value="2" name="COOPTRACK_ESTIMATE_FLAGS_FUSED">
        <description>The estimate includes information received from other trackers.</description>
      </entry>
      <entry value="4" name="COOPTRACK_ESTIMATE_FLAGS_COASTING">
        <description>The target is not currently in view of the sender (prediction only).</description>
      </entry>
      <entry value="8" name="COOPTRACK_ESTIMATE_FLAGS_LOST">
        <description>The sender has lost the target: the estimate is where its search says the target may be (road hypotheses, or a prediction whose spread exceeds the sender's limit), not a fix. Ground stations should draw it as an area; evaluation leaves it out of the sender's located tracks.</description>
      </entry>
    </enum>
    <enum name="COOPTRACK_GIMBAL_CONTROL">
      <description>How a tracker points its vehicle's gimbal, and whether the vehicle lets it (gimbal protocol v2 arbitration).</description>
      <entry value="0" name="COOPTRACK_GIMBAL_CONTROL_MOUNT">
        <description>The tracker points with MAV_CMD_DO_MOUNT_CONTROL and nothing refuses it.</description>
      </entry>
      <entry value="1" name="COOPTRACK_GIMBAL_CONTROL_WAITING">
        <description>Gimbal protocol v2: no GIMBAL_MANAGER_STATUS received yet; the tracker does not point.</description>
      </entry>
      <entry value="2" name="COOPTRACK_GIMBAL_CONTROL_IN_CONTROL">
        <description>Gimbal protocol v2: the tracker holds primary control of the gimbal, or is taking it while nobody holds it, and points with MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW.</description>
      </entry>
      <entry value="3" name="COOPTRACK_GIMBAL_CONTROL_REFUSED">
        <description>Another component (a ground station) holds primary control of the gimbal, or the vehicle refused the tracker's pointing: the tracker does not point until control is free or its own again.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="61000" name="TARGET_DETECTION">
      <description>One target detected in one camera frame, from the vehicle's (simulated) camera to its tracker. Pixels are measured from the image centre.</description>
      <field type="uint64_t" name="time_usec" units="us">Capture time of the frame (vehicle time since boot).</field>
      <field type="uint32_t" name="frame_number">Camera frame counter (dimensionless), increments by one per captured frame.</field>
      <field type="uint16_t" name="target_id">Target identifier, 0 to 65534, 65535 = unknown: a detector without identities, or a false alarm (dimensionless).</field>
      <field type="float" name="x_px" units="pix">Target image position from the image centre along camera x (right).</field>
      <field type="float" name="y_px" units="pix">Target image position from the image centre along camera y (down).</field>
      <field type="uint8_t" name="camera_id">Camera (sensor) identifier on the vehicle, 0 for the first camera (dimensionless).</field>
    </message>
    <message id="61001" name="TARGET_ESTIMATE">
      <description>A tracker's current estimate of one target (position, velocity and covariance), shared on the team link (Algorithm 1).</description>
      <field type="uint64_t" name="time_usec" units="us">Time the estimate refers to (sender time since boot).</field>
      <field type="uint64_t" name="last_observed_usec" units="us">Time of the sender's last own observation of this target (sender time since boot), 0 = never observed by the sender.</field>
      <field type="uint16_t" name="target_id">Target label, 0 to 65534: the cue's name for a cued target, else the team's label of a track started from detections (dimensionless).</field>
      <field type="int32_t" name="lat" units="degE7">Estimated target latitude, WGS-84.</field>
      <field type="int32_t" name="lon" units="degE7">Estimated target longitude, WGS-84.</field>
      <field type="float" name="vn" units="m/s">Estimated target velocity, north.</field>
      <field type="float" name="ve" units="m/s">Estimated target velocity, east.</field>
      <field type="float[10]" name="covariance">Upper triangle, row-major, of the 4x4 covariance of [north, east, vn, ve]: c00 c01 c02 c03 c11 c12 c13 c22 c23 c33. Units m^2 (position block), m^2/s (cross terms), m^2/s^2 (velocity block).</field>
      <field type="uint8_t" name="flags" enum="COOPTRACK_ESTIMATE_FLAGS" display="bitmask">Estimate properties (bitmask of COOPTRACK_ESTIMATE_FLAGS).</field>
      <extensions/>
      <field type="uint16_t" name="track_id">The sender's own number for this track, 1 to 65535, fixed for the track's life while target_id, the team's label, may change (a new track takes a peer's lower label once the two are associated); 0 = not given (a sender before cooptrack 0.3) (dimensionless).</field>
    </message>
    <message id="61002" name="PATH_CLAIM">
      <description>A tracker's planned path target for one decision epoch, ranked, used for path deconfliction (eqs. 13-17, Algorithm 2).</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the decision (sender time since boot).</field>
      <field type="uint32_t" name="epoch">Decision epoch (plan counter, dimensionless); claims of the same epoch are compared.</field>
      <field type="uint16_t" name="target_id">Claimed first-step target, 65535 = none (dimensionless).</field>
      <field type="float" name="cost">Value of the two-step path, eq. (13) (dimensionless, larger is better).</field>
      <field type="uint8_t" name="rank">Rank of this choice among the sender's options: 0 = best, 1 = next best (dimensionless).</field>
      <field type="uint16_t" name="second_target_id">Second-step target of the two-step path, 65535 = none (dimensionless).</field>
      <field type="int32_t" name="waypoint_lat" units="degE7">Latitude of the planned waypoint, WGS-84.</field>
      <field type="int32_t" name="waypoint_lon" units="degE7">Longitude of the planned waypoint, WGS-84.</field>
    </message>
    <message id="61003" name="GIMBAL_CLAIM">
      <description>A tracker's chosen gimbal pose and the targets it covers, used for gimbal deconfliction (eqs. 11-12, Algorithm 3).</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the decision (sender time since boot).</field>
      <field type="uint32_t" name="epoch">Decision epoch (plan counter, dimensionless).</field>
      <field type="float" name="cost">Cost of the chosen pose, eq. (12) (dimensionless, smaller is better).</field>
      <field type="uint16_t" name="centre_target_id">Target the pose is centred on, 65535 = none (dimensionless).</field>
      <field type="float" name="pitch_deg" units="deg">Gimbal pitch of the pose, earth frame, -90 to 90 (negative down).</field>
      <field type="float" name="yaw_deg" units="deg">Gimbal yaw of the pose, body frame, -360 to 360.</field>
      <field type="uint8_t" name="target_count">Number of valid entries in target_ids and distances_m, 0 to 16 (dimensionless).</field>
      <field type="uint16_t[16]" name="target_ids">Targets expected in view with this pose (dimensionless); entries past target_count are 65535.</field>
      <field type="float[16]" name="distances_m" units="m">Sender's distance to each target in target_ids; entries past target_count are 0.</field>
    </message>
    <message id="61004" name="TRACKER_STATUS">
      <description>Tracker health and link counters, for ground stations and logs.</description>
      <field type="uint64_t" name="time_usec" units="us">Tracker time (time since boot).</field>
      <field type="uint8_t" name="mode" enum="COOPTRACK_MODE">Operating mode (dimensionless).</field>
      <field type="uint32_t" name="packets_received">Team-link packets received in total (dimensionless count).</field>
      <field type="uint32_t" name="rejected_signature">Packets rejected for a missing, wrong or replayed signature (dimensionless count).</field>
      <field type="uint32_t" name="rejected_malformed">Packets rejected as malformed: bad CRC, length or unknown id (dimensionless count).</field>
      <field type="uint32_t" name="rejected_implausible">Messages rejected for implausible content: non-finite or out-of-range values (dimensionless count).</field>
      <field type="uint32_t" name="estimates_fused">Received estimates fused into the local tracks (dimensionless count).</field>
      <field type="uint32_t" name="path_conflicts">Path conflicts detected and resolved (dimensionless count).</field>
      <field type="uint32_t" name="gimbal_conflicts">Gimbal conflicts detected and resolved (dimensionless count).</field>
      <field type="uint16_t" name="targets_tracked">Targets with a live track (dimensionless count).</field>
      <field type="uint16_t" name="path_target_id">Current path target, 65535 = none (dimensionless).</field>
      <field type="uint8_t" name="vehicle_ok">1 if the tracker receives fresh telemetry from its vehicle, else 0 (dimensionless).</field>
      <extensions/>
      <field type="uint8_t" name="gimbal_control" enum="COOPTRACK_GIMBAL_CONTROL">How the tracker points its gimbal and whether the vehicle lets it (dimensionless).</field>
      <field type="uint32_t" name="gimbal_commands_refused">Gimbal pointing and control commands the vehicle refused with MAV_RESULT_DENIED (dimensionless count).</field>
    </message>
    <message id="61005" name="TARGET_TRUTH">
      <description>True target state from the simulator. For evaluation logs only; never used by a tracker.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="uint16_t" name="target_id">Target identifier, 0 to 65534 (dimensionless).</field>
      <field type="int32_t" name="lat" units="degE7">True target latitude, WGS-84.</field>
      <field type="int32_t" name="lon" units="degE7">True target longitude, WGS-84.</field>
      <field type="float" name="north_m" units="m">True target position north of the scenario origin.</field>
      <field type="float" name="east_m" units="m">True target position east of the scenario origin.</field>
      <field type="float" name="vn" units="m/s">True target velocity, north.</field>
      <field type="float" name="ve" units="m/s">True target velocity, east.</field>
    </message>
    <message id="61006" name="RUN_MANIFEST">
      <description>One chunk of a tracker's run manifest: everything a re-run of the tracker needs (seed, scenario, method, whether it signed, software version), a UTF-8 JSON document compressed with zlib (RFC 1950) and cut into chunks. Written at the start of the tracker's tlog; never sent on a link.</description>
      <field type="uint16_t" name="chunk_index">Index of this chunk, 0 to chunk_count - 1 (dimensionless).</field>
      <field type="uint16_t" name="chunk_count">Number of chunks in the manifest, at least 1 (dimensionless).</field>
      <field type="uint8_t" name="length">Number of valid bytes in data, 1 to 240 (dimensionless).</field>
      <field type="uint8_t[240]" name="data">The chunk's bytes of the compressed manifest (raw bytes, dimensionless); entries past length are 0.</field>
    </message>
    <message id="61007" name="CUSTODY_BID">
      <description>A tracker's bids for keeping targets in view (the custody method): for each target, the time the sender needs to bring it within its camera's reach, lowered for the targets it keeps. Every tracker assigns the targets to the team from the latest bids of each member (a balanced linear assignment), so the team agrees without negotiation. A team with more than 16 targets sends several messages with the same time.</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the bids (sender time since boot).</field>
      <field type="uint8_t" name="target_count">Number of valid entries in target_ids and bids_s, 0 to 16 (dimensionless).</field>
      <field type="uint16_t[16]" name="target_ids">Targets bid for (dimensionless); entries past target_count are 65535.</field>
      <field type="float[16]" name="bids_s" units="s">The sender's bid for each target in target_ids, smaller is better (may be negative); entries past target_count are 0.</field>
    </message>
    <message id="61008" name="PATH_OPTIONS">
      <description>A tracker's ranked path targets for one decision epoch, all in one message, used for path deconfliction (eqs. 13-17, Algorithm 2): what a PATH_CLAIM per option carries for the auction, at one message per decision whatever the number of options. Every tracker runs the same resolution over the team's latest lists.</description>
      <field type="uint64_t" name="time_usec" units="us">Time of the decision (sender time since boot).</field>
      <field type="uint32_t" name="epoch">Decision epoch (plan counter, dimensionless); lists of a newer epoch replace older ones.</field>
      <field type="uint8_t" name="option_count">Number of valid entries in target_ids and values, 1 to 8 (dimensionless).</field>
      <field type="uint16_t[8]" name="target_ids">First-step target of each option, best first (dimensionless); entries past option_count are 65535.</field>
      <field type="float[8]" name="values">Value of each option's two-step path, eq. (13) (dimensionless, larger is better); entries past option_count are 0.</field>
      <field type="uint16_t" name="second_target_id">Second-step target of the best option's path, 65535 = none (dimensionless).</field>
      <field type="int32_t" name="waypoint_lat" units="degE7">Latitude of the best option's planned waypoint, WGS-84.</field>
      <field type="int32_t" name="waypoint_lon" units="degE7">Longitude of the best option's planned waypoint, WGS-84.</field>
    </message>
  </messages>
</mavlink>
