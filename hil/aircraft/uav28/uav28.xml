<?xml version="1.0"?>
<!--
  uav28: the HIL bench's fixed-wing UAV, a Rascal-110 / Hirrus class airframe
  (2.79 m span, 0.98 m2 wing, 7 kg, electric tractor propeller).

  Written for this project from published dimensions and typical small-UAV
  stability derivatives; it is not derived from another JSBSim or FlightGear
  model. Every number and its source is listed in docs/aircraft.md.

  Conventions (JSBSim): structural frame x aft, y right, z up; positive
  elevator = trailing edge down = nose down; positive aileron = right wing
  down (roll right); positive rudder = nose left.
-->
<fdm_config name="uav28" version="2.0" release="ALPHA">

  <fileheader>
    <author> uav-formation-supervisor project </author>
    <filecreationdate> 2024-01-01 </filecreationdate>
    <description> Rascal-110/Hirrus class electric fixed-wing UAV for the HIL bench </description>
    <note> Coefficients per radian; sources in docs/aircraft.md. </note>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.98 </wingarea>
    <wingspan unit="M"> 2.79 </wingspan>
    <chord unit="M"> 0.35 </chord>
    <htailarea unit="M2"> 0.19 </htailarea>
    <htailarm unit="M"> 0.95 </htailarm>
    <vtailarea unit="M2"> 0.09 </vtailarea>
    <vtailarm unit="M"> 0.95 </vtailarm>
    <!-- The aerodynamic reference point is placed at the CG: the static margin
         is expressed through Cm_alpha instead of through a CG-AERORP offset. -->
    <location name="AERORP" unit="M"> <x> 0.45 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.20 </x> <y> 0 </y> <z> 0.05 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.80 </ixx>
    <iyy unit="KG*M2"> 0.60 </iyy>
    <izz unit="KG*M2"> 1.30 </izz>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <emptywt unit="KG"> 7.0 </emptywt>
    <location name="CG" unit="M"> <x> 0.45 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- Tricycle gear, only so that a crashed aircraft rests on the ground. -->
    <contact type="BOGEY" name="NOSE">
      <location unit="M"> <x> 0.10 </x> <y> 0 </y> <z> -0.25 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.05 </rolling_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 150 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="LEFT_MAIN">
      <location unit="M"> <x> 0.55 </x> <y> -0.25 </y> <z> -0.25 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.05 </rolling_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 150 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="RIGHT_MAIN">
      <location unit="M"> <x> 0.55 </x> <y> 0.25 </y> <z> -0.25 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.05 </rolling_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 150 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
  </ground_reactions>

  <propulsion>
    <engine file="emotor_1kw">
      <thruster file="APC_18x8E">
        <location unit="M"> <x> 0.0 </x> <y> 0 </y> <z> 0 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 0 </pitch> <yaw> 0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <!-- Autopilot first: it writes the fcs/*-cmd-norm inputs that the flight
       control channels below turn into surface positions in the same step. -->
  <system file="uav28_autopilot"/>
  <system file="uav28_battery"/>

  <flight_control name="uav28 FCS">
    <channel name="Pitch">
      <aerosurface_scale name="fcs/elevator-control">
        <input> fcs/elevator-cmd-norm </input>
        <range> <min> -0.349 </min> <max> 0.349 </max> </range>
        <output> fcs/elevator-pos-rad </output>
      </aerosurface_scale>
    </channel>
    <channel name="Roll">
      <aerosurface_scale name="fcs/aileron-control">
        <input> fcs/aileron-cmd-norm </input>
        <range> <min> -0.349 </min> <max> 0.349 </max> </range>
        <output> fcs/left-aileron-pos-rad </output>
      </aerosurface_scale>
    </channel>
    <channel name="Yaw">
      <aerosurface_scale name="fcs/rudder-control">
        <input> fcs/rudder-cmd-norm </input>
        <range> <min> -0.436 </min> <max> 0.436 </max> </range>
        <output> fcs/rudder-pos-rad </output>
      </aerosurface_scale>
    </channel>
    <channel name="Throttle">
      <!-- ESC + motor response: first order, 0.2 s time constant. -->
      <lag_filter name="fcs/throttle-lag">
        <input> fcs/throttle-cmd-norm </input>
        <c1> 5.0 </c1>
        <clipto> <min> 0 </min> <max> 1 </max> </clipto>
        <output> fcs/throttle-pos-norm </output>
      </lag_filter>
    </channel>
  </flight_control>

  <aerodynamics>

    <!-- Whole-aircraft lift curve, clean configuration, trimmed CG.
         Linear part CL0 = 0.25, CL_alpha = 4.8 /rad; CLmax = 0.82 at 7.5 deg
         puts the 1 g stall of the 7 kg aircraft near 12 m/s (sea level). -->
    <function name="aero/function/CL-alpha">
      <table>
        <independentVar lookup="row"> aero/alpha-rad </independentVar>
        <tableData>
          -1.5700   0.0000
          -0.3500  -0.5500
          -0.2000  -0.6400
          -0.1600  -0.5180
           0.0000   0.2500
           0.1000   0.7300
           0.1150   0.7900
           0.1310   0.8200
           0.1450   0.7900
           0.1700   0.6800
           0.2200   0.6200
           0.3500   0.7500
           0.7800   1.0000
           1.5700   0.0000
        </tableData>
      </table>
    </function>

    <!-- Separated-flow drag beyond the stall. -->
    <function name="aero/function/CD-stall">
      <table>
        <independentVar lookup="row"> aero/alpha-rad </independentVar>
        <tableData>
          -1.5700   1.2000
          -0.3500   0.1500
          -0.2000   0.0000
           0.1310   0.0000
           0.1700   0.0400
           0.2200   0.0800
           0.3500   0.2200
           0.7800   0.9000
           1.5700   1.3000
        </tableData>
      </table>
    </function>

    <axis name="LIFT">
      <function name="aero/force/Lift_alpha">
        <description> Lift due to alpha </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/function/CL-alpha </property>
        </product>
      </function>
      <function name="aero/force/Lift_q">
        <description> Lift due to pitch rate, CLq = 7.0 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/ci2vel </property>
          <property> velocities/q-aero-rad_sec </property>
          <value> 7.0 </value>
        </product>
      </function>
      <function name="aero/force/Lift_elevator">
        <description> Lift due to elevator, CLde = 0.35 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> fcs/elevator-pos-rad </property>
          <value> 0.35 </value>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/Drag_basic">
        <description> CD0 = 0.035, induced drag factor k = 0.053 (e = 0.75, AR = 7.94) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <value> 0.035 </value>
            <product>
              <value> 0.053 </value>
              <property> aero/function/CL-alpha </property>
              <property> aero/function/CL-alpha </property>
            </product>
            <property> aero/function/CD-stall </property>
          </sum>
        </product>
      </function>
      <function name="aero/force/Drag_beta">
        <description> Drag due to sideslip, 0.15 per rad of |beta| </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/mag-beta-rad </property>
          <value> 0.15 </value>
        </product>
      </function>
      <function name="aero/force/Drag_elevator">
        <description> Drag due to elevator, 0.05 per rad of |de| </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <abs> <property> fcs/elevator-pos-rad </property> </abs>
          <value> 0.05 </value>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/Side_beta">
        <description> CYbeta = -0.35 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/beta-rad </property>
          <value> -0.35 </value>
        </product>
      </function>
      <function name="aero/force/Side_rudder">
        <description> CYdr = 0.15 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> 0.15 </value>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/Roll_beta">
        <description> Clbeta = -0.08 (dihedral effect) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property>
          <value> -0.08 </value>
        </product>
      </function>
      <function name="aero/moment/Roll_p">
        <description> Clp = -0.48 (roll damping) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
          <value> -0.48 </value>
        </product>
      </function>
      <function name="aero/moment/Roll_r">
        <description> Clr = 0.25 CL (yaw rate) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
          <property> aero/function/CL-alpha </property>
          <value> 0.25 </value>
        </product>
      </function>
      <function name="aero/moment/Roll_aileron">
        <description> Clda = 0.15 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/left-aileron-pos-rad </property>
          <value> 0.15 </value>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/Pitch_zero">
        <description> Cm0 = 0.02 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> 0.02 </value>
        </product>
      </function>
      <function name="aero/moment/Pitch_alpha">
        <description> Cmalpha = -0.6 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> aero/alpha-rad </property>
          <value> -0.6 </value>
        </product>
      </function>
      <function name="aero/moment/Pitch_q">
        <description> Cmq = -12 (pitch damping) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> aero/ci2vel </property>
          <property> velocities/q-aero-rad_sec </property>
          <value> -12.0 </value>
        </product>
      </function>
      <function name="aero/moment/Pitch_alphadot">
        <description> Cmalphadot = -4 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> aero/ci2vel </property>
          <property> aero/alphadot-rad_sec </property>
          <value> -4.0 </value>
        </product>
      </function>
      <function name="aero/moment/Pitch_elevator">
        <description> Cmde = -1.1 (positive elevator = nose down) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> fcs/elevator-pos-rad </property>
          <value> -1.1 </value>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/Yaw_beta">
        <description> Cnbeta = 0.08 (weathercock stability) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property>
          <value> 0.08 </value>
        </product>
      </function>
      <function name="aero/moment/Yaw_r">
        <description> Cnr = -0.15 (yaw damping) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
          <value> -0.15 </value>
        </product>
      </function>
      <function name="aero/moment/Yaw_p">
        <description> Cnp = -0.1 CL </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
          <property> aero/function/CL-alpha </property>
          <value> -0.1 </value>
        </product>
      </function>
      <function name="aero/moment/Yaw_aileron">
        <description> Cnda = -0.01 (adverse yaw) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/left-aileron-pos-rad </property>
          <value> -0.01 </value>
        </product>
      </function>
      <function name="aero/moment/Yaw_rudder">
        <description> Cndr = -0.06 (positive rudder = nose left) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> -0.06 </value>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
