<?xml version="1.0"?>
<!--
  Flight control system of b747_ftc (shared with ../b747_ftc_uncalibrated).

  Public property contract (radians, EPR):
    commands   fcs/elevator-cmd-rad, fcs/stabilizer-cmd-rad, fcs/epr-cmd
    positions  fcs/elevator-pos-rad, fcs/stabilizer-pos-rad, propulsion/epr
    faults     aero/elevator-effectiveness, aero/stabilizer-effectiveness (1 nominal),
               aero/damage-scale (1 nominal), fcs/<surface>-actuator/malfunction/fail_stuck
  Each surface: command -> JSBSim <actuator> (first-order lag, then rate limit, then position clip,
  FGActuator's order). The actuator figures are properties under fcs/params/ so that the plant can
  set them from cosim/plants/actuators.py (and scenario overrides) before trimming.
  No lag: FGActuator's lag cannot be switched off by its figure (a zero bandwidth gives the Tustin
  coefficients ca = 0, cb = 1, which hold the output still), so each actuator has an unlagged twin
  (same input, rate limit and clip, no <lag>) and a switch selects the twin when
  fcs/params/<actuator>-lag-off = 1 (assumption ladder, README.md). At 0 (default) the position is
  the lagged actuator's output, unchanged. Both run every frame; a stuck malfunction must be set on
  both (the plant does).

  Trim: JSBSim's trimmer drives fcs/pitch-trim-cmd-norm (pitch axis) and the placeholder engine's
  throttle (forward axis). With fcs/trim-mode = 1 these are routed to the stabilizer demand and to the
  EPR demand, so the trim lands on the stabilizer with the elevator at its command (zero), as on the
  real aeroplane. After trimming, the plant copies the trimmed stabilizer position and EPR into
  fcs/stabilizer-cmd-rad and fcs/epr-cmd and sets fcs/trim-mode = 0; the switches below then pass the
  public commands.
-->
<flight_control name="b747_ftc">
  <property value="0.0">fcs/elevator-cmd-rad</property>
  <property value="0.0">fcs/stabilizer-cmd-rad</property>
  <property value="1.15">fcs/epr-cmd</property>
  <property value="0">fcs/trim-mode</property>
  <property value="20.0">fcs/flap-setting-deg</property>

  <property value="1.0">aero/elevator-effectiveness</property>
  <property value="1.0">aero/stabilizer-effectiveness</property>
  <property value="1.0">aero/damage-scale</property>

  <!-- defaults equal to cosim/plants/actuators.py; the plant writes them again before trim -->
  <property value="15.0">fcs/params/elevator-lag-rad_s</property>
  <property value="0.645772">fcs/params/elevator-rate-rad_s</property>
  <property value="-0.349066">fcs/params/elevator-min-rad</property>
  <property value="0.296706">fcs/params/elevator-max-rad</property>
  <property value="10.0">fcs/params/stabilizer-lag-rad_s</property>
  <property value="0.0174533">fcs/params/stabilizer-rate-rad_s</property>
  <property value="-0.20944">fcs/params/stabilizer-min-rad</property>
  <property value="0.0523599">fcs/params/stabilizer-max-rad</property>
  <property value="0.666667">fcs/params/engine-lag-rad_s</property>
  <property value="1.0">fcs/params/epr-min</property>
  <property value="1.601864">fcs/params/epr-max</property>
  <property value="0">fcs/params/elevator-lag-off</property>
  <property value="0">fcs/params/stabilizer-lag-off</property>
  <property value="0">fcs/params/engine-lag-off</property>

  <channel name="pitch">
    <pure_gain name="fcs/stabilizer-trim-rad">
      <!-- trimmer range [-1, 1] mapped onto +-12 deg; positive trim = nose up = stabilizer LE down -->
      <input>fcs/pitch-trim-cmd-norm</input>
      <gain>-0.20944</gain>
    </pure_gain>
    <switch name="fcs/stabilizer-demand-rad">
      <default value="fcs/stabilizer-cmd-rad"/>
      <test value="fcs/stabilizer-trim-rad">
        fcs/trim-mode == 1
      </test>
    </switch>
    <actuator name="fcs/stabilizer-actuator">
      <input>fcs/stabilizer-demand-rad</input>
      <lag>fcs/params/stabilizer-lag-rad_s</lag>
      <rate_limit>fcs/params/stabilizer-rate-rad_s</rate_limit>
      <clipto>
        <min>fcs/params/stabilizer-min-rad</min>
        <max>fcs/params/stabilizer-max-rad</max>
      </clipto>
    </actuator>
    <actuator name="fcs/stabilizer-actuator-unlagged">
      <input>fcs/stabilizer-demand-rad</input>
      <rate_limit>fcs/params/stabilizer-rate-rad_s</rate_limit>
      <clipto>
        <min>fcs/params/stabilizer-min-rad</min>
        <max>fcs/params/stabilizer-max-rad</max>
      </clipto>
    </actuator>
    <switch name="fcs/stabilizer-position">
      <default value="fcs/stabilizer-actuator"/>
      <test value="fcs/stabilizer-actuator-unlagged">
        fcs/params/stabilizer-lag-off == 1
      </test>
      <output>fcs/stabilizer-pos-rad</output>
    </switch>
    <actuator name="fcs/elevator-actuator">
      <input>fcs/elevator-cmd-rad</input>
      <lag>fcs/params/elevator-lag-rad_s</lag>
      <rate_limit>fcs/params/elevator-rate-rad_s</rate_limit>
      <clipto>
        <min>fcs/params/elevator-min-rad</min>
        <max>fcs/params/elevator-max-rad</max>
      </clipto>
    </actuator>
    <actuator name="fcs/elevator-actuator-unlagged">
      <input>fcs/elevator-cmd-rad</input>
      <rate_limit>fcs/params/elevator-rate-rad_s</rate_limit>
      <clipto>
        <min>fcs/params/elevator-min-rad</min>
        <max>fcs/params/elevator-max-rad</max>
      </clipto>
    </actuator>
    <switch name="fcs/elevator-position">
      <default value="fcs/elevator-actuator"/>
      <test value="fcs/elevator-actuator-unlagged">
        fcs/params/elevator-lag-off == 1
      </test>
      <output>fcs/elevator-pos-rad</output>
    </switch>
  </channel>

  <channel name="engines">
    <fcs_function name="fcs/epr-trim">
      <!-- trimmer throttle [0, 1] mapped onto [EPR min, EPR max] -->
      <function>
        <sum>
          <property>fcs/params/epr-min</property>
          <product>
            <property>fcs/throttle-cmd-norm[0]</property>
            <difference>
              <property>fcs/params/epr-max</property>
              <property>fcs/params/epr-min</property>
            </difference>
          </product>
        </sum>
      </function>
    </fcs_function>
    <switch name="fcs/epr-demand">
      <default value="fcs/epr-cmd"/>
      <test value="fcs/epr-trim">
        fcs/trim-mode == 1
      </test>
    </switch>
    <actuator name="fcs/engine-actuator">
      <!-- aggregated first-order engine lag of the four engines -->
      <input>fcs/epr-demand</input>
      <lag>fcs/params/engine-lag-rad_s</lag>
      <clipto>
        <min>fcs/params/epr-min</min>
        <max>fcs/params/epr-max</max>
      </clipto>
    </actuator>
    <actuator name="fcs/engine-actuator-unlagged">
      <input>fcs/epr-demand</input>
      <clipto>
        <min>fcs/params/epr-min</min>
        <max>fcs/params/epr-max</max>
      </clipto>
    </actuator>
    <switch name="fcs/engine-position">
      <default value="fcs/engine-actuator"/>
      <test value="fcs/engine-actuator-unlagged">
        fcs/params/engine-lag-off == 1
      </test>
      <output>propulsion/epr</output>
    </switch>
  </channel>

  <channel name="lateral">
    <!-- Not part of the paper's (longitudinal) model: a wings-leveller and yaw damper keep the
         lateral-directional modes (spiral, Dutch roll) from drifting during long or turbulent runs. -->
    <fcs_function name="fcs/aileron-pos-rad">
      <function>
        <product>
          <value>-1.0</value>
          <sum>
            <property>attitude/phi-rad</property>
            <product> <value>0.5</value> <property>velocities/p-aero-rad_sec</property> </product>
          </sum>
        </product>
      </function>
      <clipto> <min>-0.35</min> <max>0.35</max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/rudder-pos-rad">
      <function>
        <product> <value>1.0</value> <property>velocities/r-aero-rad_sec</property> </product>
      </function>
      <clipto> <min>-0.35</min> <max>0.35</max> </clipto>
    </fcs_function>
  </channel>
</flight_control>
