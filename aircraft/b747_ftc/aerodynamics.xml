<?xml version="1.0"?>
<!--
  Aerodynamics of b747_ftc, calibrated to the seed paper's design point (flaps 20, 263 t, 92.6 m/s,
  600 m). Quasi-steady build-up about the CG; coefficients per radian.
  Calibration: aircraft/b747_ftc/derive_coefficients.py solves for the derivatives marked [cal] so
  that the linearization at trim equals the paper's A_p, B_p (README.md, "Calibration"); the JSBSim
  linearization (python -m cosim linearize) verifies them. Figures marked [src] are JSBSim's bundled
  aircraft/B747/B747.xml. Figures marked [shape] give the model its behaviour away from the design point
  (stall, flaps) and are plausible shapes, not data.
  Faults: aero/elevator-effectiveness and aero/stabilizer-effectiveness scale every term of their
  surface; aero/damage-scale (1 - damage fraction) scales the lift-curve slope term and the Cm_alpha
  and Cm_q terms: the derivatives the paper's 10 % damage A^delta changes (Zalpha, Malpha, Mq).
  Assumption ladder (issue 14; README.md, "Assumption ladder"): three switches, all 0 (the full
  airframe) by default, each removing one effect the paper's linear model leaves out:
    cosim/ladder/air-held             every term sees the trim air: dynamic pressure with the trim
                                      density, Mach with the trim speed of sound
    cosim/ladder/aero-linear          the alpha-lift and stall-drag tables and the drag polar are
                                      replaced by their value and slope at trim
    cosim/ladder/fault-deviation-only a loss of effectiveness scales only the surface's deflection
                                      from its trim position, damage only the alpha deviation
  The values at trim (cosim/trim/*) are written by cosim/plants/jsbsim_plant.py after each trim.
  With a switch at 0 each term is computed exactly as without the switches (the same operations on
  the same numbers, so flights are bit-for-bit those of the airframe before the switches existed):
  a switched term is an <ifthen> whose "else" branch is the original expression.
-->
<aerodynamics>
  <alphalimits unit="DEG"> <min>-5</min> <max>15</max> </alphalimits>

  <!-- Assumption-ladder switches (0 = the full airframe) and the trim values they need. -->
  <property value="0">cosim/ladder/air-held</property>
  <property value="0">cosim/ladder/aero-linear</property>
  <property value="0">cosim/ladder/fault-deviation-only</property>
  <property value="0">cosim/trim/alpha-rad</property>
  <property value="0">cosim/trim/alpha-lift-rad</property>            <!-- aero/alpha-lift-table-rad -->
  <property value="0">cosim/trim/alpha-lift-slope</property>          <!-- its d/d alpha (1) -->
  <property value="0">cosim/trim/stall-drag</property>                <!-- aero/stall-drag-table -->
  <property value="0">cosim/trim/stall-drag-slope</property>          <!-- its d/d alpha (1/rad) -->
  <property value="0">cosim/trim/cl-wb-undamaged</property>
  <property value="0">cosim/trim/rho-slugs_ft3</property>
  <property value="0">cosim/trim/a-fps</property>
  <property value="0">cosim/trim/elevator-rad</property>
  <property value="0">cosim/trim/stabilizer-rad</property>

  <!-- The dynamic pressure and Mach number every term uses: the atmosphere's, or (air-held) the
       trim density and speed of sound at the present airspeed. -->
  <function name="aero/qbar-used-psf">
    <ifthen>
      <property>cosim/ladder/air-held</property>
      <product>
        <property>aero/qbar-psf</property>
        <quotient>
          <property>cosim/trim/rho-slugs_ft3</property>
          <property>atmosphere/rho-slugs_ft3</property>
        </quotient>
      </product>
      <property>aero/qbar-psf</property>
    </ifthen>
  </function>
  <function name="aero/mach-used">
    <ifthen>
      <property>cosim/ladder/air-held</property>
      <product>
        <property>velocities/mach</property>
        <quotient>
          <property>atmosphere/a-fps</property>
          <property>cosim/trim/a-fps</property>
        </quotient>
      </product>
      <property>velocities/mach</property>
    </ifthen>
  </function>

  <!-- Surface deflections as the fault-deviation-only terms see them: the trim deflection plus the
       effectiveness times the deviation from it (the paper's fault scales the B_p column, i.e. the
       deviation only). Used only when cosim/ladder/fault-deviation-only is 1. -->
  <function name="aero/elevator-effective-rad">
    <sum>
      <property>cosim/trim/elevator-rad</property>
      <product>
        <property>aero/elevator-effectiveness</property>
        <difference> <property>fcs/elevator-pos-rad</property> <property>cosim/trim/elevator-rad</property> </difference>
      </product>
    </sum>
  </function>
  <function name="aero/stabilizer-effective-rad">
    <sum>
      <property>cosim/trim/stabilizer-rad</property>
      <product>
        <property>aero/stabilizer-effectiveness</property>
        <difference> <property>fcs/stabilizer-pos-rad</property> <property>cosim/trim/stabilizer-rad</property> </difference>
      </product>
    </sum>
  </function>

  <!-- [shape] effective angle for the lift-curve slope: linear from -10 to 10 deg, stall break, CL max
       near 14-15 deg (CL about 1.83 at flaps 20), post-stall loss of lift, no lift at +-90 deg -->
  <function name="aero/alpha-lift-table-rad">
    <table>
      <independentVar>aero/alpha-rad</independentVar>
      <tableData>
        -1.5708  -0.1068
        -0.5236  -0.1745
        -0.2618  -0.2094
        -0.1745  -0.1745
         0.1745   0.1745
         0.2094   0.2059
         0.2443   0.2304
         0.2618   0.2356
         0.2967   0.2182
         0.3491   0.1745
         0.5236   0.1222
         0.7854   0.0800
         1.5708  -0.1068
      </tableData>
    </table>
  </function>
  <!-- the table, or (aero-linear) its tangent at trim -->
  <function name="aero/alpha-lift-rad">
    <ifthen>
      <property>cosim/ladder/aero-linear</property>
      <sum>
        <property>cosim/trim/alpha-lift-rad</property>
        <product>
          <property>cosim/trim/alpha-lift-slope</property>
          <difference> <property>aero/alpha-rad</property> <property>cosim/trim/alpha-rad</property> </difference>
        </product>
      </sum>
      <property>aero/alpha-lift-table-rad</property>
    </ifthen>
  </function>

  <!-- [shape] separated-flow drag beyond the stall break -->
  <function name="aero/stall-drag-table">
    <table>
      <independentVar>aero/alpha-rad</independentVar>
      <tableData>
        -1.5708  1.500
        -0.5236  0.400
        -0.3491  0.120
        -0.2618  0.030
        -0.1745  0.000
         0.1745  0.000
         0.2618  0.030
         0.3491  0.120
         0.5236  0.400
         1.5708  1.500
      </tableData>
    </table>
  </function>
  <!-- the table, or (aero-linear) its tangent at trim -->
  <function name="aero/stall-drag">
    <ifthen>
      <property>cosim/ladder/aero-linear</property>
      <sum>
        <property>cosim/trim/stall-drag</property>
        <product>
          <property>cosim/trim/stall-drag-slope</property>
          <difference> <property>aero/alpha-rad</property> <property>cosim/trim/alpha-rad</property> </difference>
        </product>
      </sum>
      <property>aero/stall-drag-table</property>
    </ifthen>
  </function>

  <!-- wing-body lift coefficient: CL0(flap) + CL_alpha * alpha_lift -->
  <function name="aero/cl-wb">
    <sum>
      <table>
        <!-- CL at zero alpha. Clean 0.20 [src]; 0.5711 at flaps 20 [cal: sets the trim alpha to 5 deg];
             the other flap settings [shape] -->
        <independentVar>fcs/flap-setting-deg</independentVar>
        <tableData>
           0.0   0.2000
          10.0   0.3900
          20.0   0.5711
          30.0   0.7200
        </tableData>
      </table>
      <ifthen>
        <!-- fault-deviation-only: damage scales the alpha-lift's deviation from trim -->
        <property>cosim/ladder/fault-deviation-only</property>
        <product>
          <sum>
            <property>cosim/trim/alpha-lift-rad</property>
            <product>
              <property>aero/damage-scale</property>
              <difference> <property>aero/alpha-lift-rad</property> <property>cosim/trim/alpha-lift-rad</property> </difference>
            </product>
          </sum>
          <value>5.3470</value>
        </product>
        <product>
          <property>aero/damage-scale</property>
          <property>aero/alpha-lift-rad</property>
          <value>5.3470</value>  <!-- CL_alpha [cal]; the source's slope is 4.35 -->
        </product>
      </ifthen>
    </sum>
  </function>

  <!-- the same without the damage scale: the drag polar is a function of attitude, so airframe damage
       (which weakens the lift-curve slope) does not also change the drag -->
  <function name="aero/cl-wb-undamaged">
    <sum>
      <table>
        <!-- CL at zero alpha. Clean 0.20 [src]; 0.5711 at flaps 20 [cal: sets the trim alpha to 5 deg];
             the other flap settings [shape] -->
        <independentVar>fcs/flap-setting-deg</independentVar>
        <tableData>
           0.0   0.2000
          10.0   0.3900
          20.0   0.5711
          30.0   0.7200
        </tableData>
      </table>
      <product>
        <property>aero/alpha-lift-rad</property>
        <value>5.3470</value>  <!-- CL_alpha [cal]; the source's slope is 4.35 -->
      </product>
    </sum>
  </function>

  <axis name="LIFT">
    <function name="aero/coefficient/CLwb">
      <description>Wing-body lift</description>
      <product>
        <property>aero/qbar-used-psf</property>
        <property>metrics/Sw-sqft</property>
        <property>aero/cl-wb</property>
      </product>
    </function>
    <function name="aero/coefficient/CLq">
      <description>Lift due to pitch rate. [cal] -22.915: the paper's alphadot/q entry 1.1071 (above 1)
        needs a lift that falls with pitch rate; it stands in for the alpha-rate effects folded
        into the paper's model.</description>
      <product>
        <property>aero/qbar-used-psf</property>
        <property>metrics/Sw-sqft</property>
        <property>aero/ci2vel</property>
        <property>velocities/q-aero-rad_sec</property>
        <value>-22.915</value>
      </product>
    </function>
    <function name="aero/coefficient/CLde">
      <description>Lift due to elevator [cal] 0.33851 (source 0.20)</description>
      <ifthen>
        <property>cosim/ladder/fault-deviation-only</property>
        <product>
          <property>aero/qbar-used-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/elevator-effective-rad</property>
          <value>0.33851</value>
        </product>
        <product>
          <property>aero/qbar-used-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/elevator-pos-rad</property>
          <property>aero/elevator-effectiveness</property>
          <value>0.33851</value>
        </product>
      </ifthen>
    </function>
    <function name="aero/coefficient/CLds">
      <description>Lift due to stabilizer [cal] 0.78762</description>
      <ifthen>
        <property>cosim/ladder/fault-deviation-only</property>
        <product>
          <property>aero/qbar-used-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/stabilizer-effective-rad</property>
          <value>0.78762</value>
        </product>
        <product>
          <property>aero/qbar-used-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/stabilizer-pos-rad</property>
          <property>aero/stabilizer-effectiveness</property>
          <value>0.78762</value>
        </product>
      </ifthen>
    </function>
  </axis>

  <axis name="DRAG">
    <function name="aero/coefficient/CD">
      <description>Polar CD0(flap) + k (CL_wb - 0.20)^2 plus stall drag. CD0 0.017 clean [src],
        0.026789 at flaps 20 [cal: trims at 25.6 % of rated thrust]; k 0.092861 [cal: the paper's
        dVdot/dalpha]; minimum-drag CL 0.20 = the clean zero-alpha CL [src]. aero-linear: the polar and
        the stall drag are replaced by their tangents at trim.</description>
      <product>
        <property>aero/qbar-used-psf</property>
        <property>metrics/Sw-sqft</property>
        <sum>
          <table>
            <independentVar>fcs/flap-setting-deg</independentVar>
            <tableData>
               0.0   0.017000
              10.0   0.020500
              20.0   0.026789
              30.0   0.045000
            </tableData>
          </table>
          <ifthen>
            <!-- aero-linear: the polar's tangent at the trim CL,
                 k (CLt - 0.2)^2 + 2 k (CLt - 0.2) (CL_wb - CLt) -->
            <property>cosim/ladder/aero-linear</property>
            <sum>
              <product>
                <value>0.092861</value>
                <pow>
                  <difference> <property>cosim/trim/cl-wb-undamaged</property> <value>0.20</value> </difference>
                  <value>2.0</value>
                </pow>
              </product>
              <product>
                <value>0.185722</value>  <!-- 2 k -->
                <difference> <property>cosim/trim/cl-wb-undamaged</property> <value>0.20</value> </difference>
                <difference> <property>aero/cl-wb-undamaged</property> <property>cosim/trim/cl-wb-undamaged</property> </difference>
              </product>
            </sum>
            <product>
              <value>0.092861</value>
              <pow>
                <difference> <property>aero/cl-wb-undamaged</property> <value>0.20</value> </difference>
                <value>2.0</value>
              </pow>
            </product>
          </ifthen>
          <property>aero/stall-drag</property>
        </sum>
      </product>
    </function>
    <function name="aero/coefficient/CDds">
      <description>Drag due to stabilizer [cal] 0.018237 per rad (the paper's dVdot/d delta_s;
        its dVdot/d delta_e is zero, so the elevator has no drag term)</description>
      <ifthen>
        <property>cosim/ladder/fault-deviation-only</property>
        <product>
          <property>aero/qbar-used-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/stabilizer-effective-rad</property>
          <value>0.018237</value>
        </product>
        <product>
          <property>aero/qbar-used-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/stabilizer-pos-rad</property>
          <property>aero/stabilizer-effectiveness</property>
          <value>0.018237</value>
        </product>
      </ifthen>
    </function>
  </axis>

  <axis name="SIDE">
    <function name="aero/coefficient/CYb">
      <description>Side force due to beta [src] -1.0</description>
      <product>
        <property>aero/qbar-used-psf</property>
        <property>metrics/Sw-sqft</property>
        <property>aero/beta-rad</property>
        <value>-1.0</value>
      </product>
    </function>
  </axis>

  <axis name="ROLL">
    <function name="aero/coefficient/Clb">
      <description>Roll moment due to beta [src] -0.10</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/bw-ft</property> <property>aero/beta-rad</property>
        <value>-0.10</value>
      </product>
    </function>
    <function name="aero/coefficient/Clp">
      <description>Roll damping [src] -0.40</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/bw-ft</property> <property>aero/bi2vel</property>
        <property>velocities/p-aero-rad_sec</property>
        <value>-0.40</value>
      </product>
    </function>
    <function name="aero/coefficient/Clr">
      <description>Roll moment due to yaw rate [src] 0.15</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/bw-ft</property> <property>aero/bi2vel</property>
        <property>velocities/r-aero-rad_sec</property>
        <value>0.15</value>
      </product>
    </function>
    <function name="aero/coefficient/Clda">
      <description>Roll moment due to aileron [src] 0.10</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/bw-ft</property> <property>fcs/aileron-pos-rad</property>
        <value>0.10</value>
      </product>
    </function>
  </axis>

  <axis name="PITCH">
    <function name="aero/coefficient/Cm0">
      <description>Zero-alpha pitching moment. [cal] -0.023052 at flaps 20 (puts the trimmed
        stabilizer at -2 deg); the other flap settings [shape]</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/cbarw-ft</property>
        <table>
          <independentVar>fcs/flap-setting-deg</independentVar>
          <tableData>
             0.0   0.0300
            10.0   0.0050
            20.0  -0.023052
            30.0  -0.0500
          </tableData>
        </table>
      </product>
    </function>
    <function name="aero/coefficient/Cmalpha">
      <description>Pitch stiffness [cal] -1.1173 (source -0.70 about a reference point 50 in aft of
        the CG, about -1.36 about the CG). Linear in alpha at all angles: the tail keeps the nose-down
        stiffness past the wing's stall. fault-deviation-only: damage scales the deviation from the
        trim alpha.</description>
      <ifthen>
        <property>cosim/ladder/fault-deviation-only</property>
        <product>
          <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <sum>
            <property>cosim/trim/alpha-rad</property>
            <product>
              <property>aero/damage-scale</property>
              <difference> <property>aero/alpha-rad</property> <property>cosim/trim/alpha-rad</property> </difference>
            </product>
          </sum>
          <value>-1.1173</value>
        </product>
        <product>
          <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property> <property>aero/damage-scale</property>
          <property>aero/alpha-rad</property>
          <value>-1.1173</value>
        </product>
      </ifthen>
    </function>
    <function name="aero/coefficient/Cmq">
      <description>Pitch damping [cal] -21.897 (source Cmq -21 plus Cmadot -4). The trim pitch rate is
        zero, so damage already scales only the deviation: no fault-deviation-only branch.</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/cbarw-ft</property> <property>aero/damage-scale</property>
        <property>aero/ci2vel</property> <property>velocities/q-aero-rad_sec</property>
        <value>-21.897</value>
      </product>
    </function>
    <function name="aero/coefficient/Cmde">
      <description>Pitch moment due to elevator [cal] -1.3259 (source -1.30 at low Mach)</description>
      <ifthen>
        <property>cosim/ladder/fault-deviation-only</property>
        <product>
          <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property> <property>aero/elevator-effective-rad</property>
          <value>-1.3259</value>
        </product>
        <product>
          <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property> <property>fcs/elevator-pos-rad</property>
          <property>aero/elevator-effectiveness</property>
          <value>-1.3259</value>
        </product>
      </ifthen>
    </function>
    <function name="aero/coefficient/Cmds">
      <description>Pitch moment due to stabilizer [cal] -2.8906</description>
      <ifthen>
        <property>cosim/ladder/fault-deviation-only</property>
        <product>
          <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property> <property>aero/stabilizer-effective-rad</property>
          <value>-2.8906</value>
        </product>
        <product>
          <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property> <property>fcs/stabilizer-pos-rad</property>
          <property>aero/stabilizer-effectiveness</property>
          <value>-2.8906</value>
        </product>
      </ifthen>
    </function>
    <function name="aero/coefficient/CmMach">
      <description>Pitch moment due to Mach about the design Mach 0.27398 [cal] 0.43125: the paper's
        dqdot/dV entry 0.0004 needs it (no independent source for its size or sign)</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/cbarw-ft</property>
        <difference> <property>aero/mach-used</property> <value>0.27398</value> </difference>
        <value>0.43125</value>
      </product>
    </function>
  </axis>

  <axis name="YAW">
    <function name="aero/coefficient/Cnb">
      <description>Yaw moment due to beta [src] 0.12</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/bw-ft</property> <property>aero/beta-rad</property>
        <value>0.12</value>
      </product>
    </function>
    <function name="aero/coefficient/Cnr">
      <description>Yaw damping [src] -0.15</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/bw-ft</property> <property>aero/bi2vel</property>
        <property>velocities/r-aero-rad_sec</property>
        <value>-0.15</value>
      </product>
    </function>
    <function name="aero/coefficient/Cndr">
      <description>Yaw moment due to rudder [src] -0.10</description>
      <product>
        <property>aero/qbar-used-psf</property> <property>metrics/Sw-sqft</property>
        <property>metrics/bw-ft</property> <property>fcs/rudder-pos-rad</property>
        <value>-0.10</value>
      </product>
    </function>
  </axis>
</aerodynamics>
