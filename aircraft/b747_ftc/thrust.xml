<?xml version="1.0"?>
<!-- Aggregated thrust of the four engines as a function of EPR:
       T = K * (p / p0) * (EPR - 1),   K = 363,869.5 lbf (1,618,572 N) per unit EPR.
     At a fixed EPR (a fixed nozzle pressure ratio) net thrust scales with ambient pressure; the weak
     Mach (ram) effect below M 0.4 is left out. K is calibrated so that dVdot/dEPR at the design point
     equals the seed paper's B_p entry, 5.7071 m/s^2 per unit EPR (README.md, "Calibration").
     Thrust line: parallel to the body x axis, through x = 1176 in (the mean station of the bundled
     B747.xml engines) and z = -94.2 in, i.e. 70.2 in (1.784 m) below the CG; that depth is calibrated
     so that the pitch acceleration per EPR equals the paper's B_p entry 0.0599 (the bundled engines'
     mean thrust line is 85 in below the CG).
     Assumption ladder (README.md, "Assumption ladder"): cosim/ladder/thrust-lapse-held = 1 holds the
     pressure ratio at its trim value cosim/trim/delta (written by the plant after each trim), so the
     thrust per EPR does not change with altitude; 0 (default) is the thrust law above, computed with
     exactly the same operations. -->
<external_reactions>
  <property value="363869.5">propulsion/thrust-per-epr-lbf</property>
  <property value="0">cosim/ladder/thrust-lapse-held</property>
  <property value="0">cosim/trim/delta</property>
  <force name="thrust" frame="BODY">
    <function>
      <product>
        <property>propulsion/thrust-per-epr-lbf</property>
        <ifthen>
          <property>cosim/ladder/thrust-lapse-held</property>
          <property>cosim/trim/delta</property>
          <property>atmosphere/delta</property>
        </ifthen>
        <difference>
          <property>propulsion/epr</property>
          <value>1.0</value>
        </difference>
      </product>
    </function>
    <location unit="IN"> <x> 1176 </x> <y> 0 </y> <z> -94.24 </z> </location>
    <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
  </force>
</external_reactions>
