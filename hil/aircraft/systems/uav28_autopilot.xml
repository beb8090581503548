<?xml version="1.0"?>
<!--
  uav28 autopilot: plays the aircraft's own autopilot that takes the
  supervisor's targets (true heading, altitude, airspeed). Targets persist:
  when the supervisor stops sending, the autopilot holds its last targets.

  Loops (gains in docs/aircraft.md):
    heading hold : heading error (wrapped to +/-180 deg) x gain -> bank command,
                   limited to ap/bank-limit-deg -> roll PI + roll-rate damping -> aileron
    altitude hold: altitude error x gain -> climb-rate command, limited to
                   ap/climb-limit-mps -> climb-rate PI (+ flight-path feed-forward)
                   -> pitch command (limited) -> pitch PI + pitch-rate damping -> elevator
    speed hold   : target airspeed (clamped to ap/speed-min/max-kts) -> throttle
                   feed-forward table + PI with anti-windup
    turn coordinator: rudder from sideslip and yaw rate.
-->
<system name="uav28 autopilot">

  <!-- Targets (written by hil/fdm.py; edge units inside JSBSim). -->
  <property value="0.0">   ap/target-heading-deg </property>
  <property value="328.1"> ap/target-altitude-ft </property>
  <property value="38.88"> ap/target-speed-kts </property>

  <!-- Limits. -->
  <property value="30.0">  ap/bank-limit-deg </property>
  <property value="3.0">   ap/climb-limit-mps </property>
  <property value="0.30">  ap/pitch-limit-rad </property>
  <property value="25.3">  ap/speed-min-kts </property>  <!-- 13 m/s -->
  <property value="58.3">  ap/speed-max-kts </property>  <!-- 30 m/s -->

  <!-- Gains. -->
  <property value="0.8">   ap/heading-gain </property>      <!-- deg bank per deg heading error -->
  <property value="0.35">  ap/altitude-gain </property>     <!-- (m/s climb) per m error -->

  <channel name="Heading hold">
    <!-- heading error wrapped to [-180, 180): e - 360 floor((e + 180) / 360).
         (JSBSim's <mod> works on integers, which would leave a 1 deg dead band.) -->
    <fcs_function name="ap/heading-error-raw-deg">
      <function>
        <difference>
          <property> ap/target-heading-deg </property>
          <property> attitude/psi-deg </property>
        </difference>
      </function>
    </fcs_function>
    <fcs_function name="ap/heading-error-deg">
      <function>
        <difference>
          <property> ap/heading-error-raw-deg </property>
          <product>
            <value> 360 </value>
            <floor>
              <quotient>
                <sum> <property> ap/heading-error-raw-deg </property> <value> 180 </value> </sum>
                <value> 360 </value>
              </quotient>
            </floor>
          </product>
        </difference>
      </function>
    </fcs_function>

    <pure_gain name="ap/bank-cmd-raw-deg">
      <input> ap/heading-error-deg </input>
      <gain> ap/heading-gain </gain>
      <clipto> <min> -ap/bank-limit-deg </min> <max> ap/bank-limit-deg </max> </clipto>
    </pure_gain>

    <lag_filter name="ap/bank-cmd-deg">
      <input> ap/bank-cmd-raw-deg </input>
      <c1> 2.0 </c1>
    </lag_filter>

    <fcs_function name="ap/roll-error-rad">
      <function>
        <difference>
          <product> <property> ap/bank-cmd-deg </property> <value> 0.0174533 </value> </product>
          <property> attitude/phi-rad </property>
        </difference>
      </function>
    </fcs_function>

    <pid name="ap/roll-pi">
      <input> ap/roll-error-rad </input>
      <kp> 2.5 </kp>
      <ki> 0.5 </ki>
      <kd> 0.0 </kd>
    </pid>

    <summer name="ap/aileron-cmd">
      <input> ap/roll-pi </input>
      <input> -ap/roll-rate-damping </input>
      <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      <output> fcs/aileron-cmd-norm </output>
    </summer>

    <pure_gain name="ap/roll-rate-damping">
      <input> velocities/p-rad_sec </input>
      <gain> 0.15 </gain>
    </pure_gain>
  </channel>

  <channel name="Turn coordinator">
    <!-- Positive beta (wind from the right) needs nose right = negative rudder. -->
    <fcs_function name="ap/rudder-cmd">
      <function>
        <sum>
          <product> <value> -2.0 </value> <property> aero/beta-rad </property> </product>
          <product> <value> 0.0 </value> <property> velocities/r-rad_sec </property> </product>
        </sum>
      </function>
      <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      <output> fcs/rudder-cmd-norm </output>
    </fcs_function>
  </channel>

  <channel name="Altitude hold">
    <fcs_function name="ap/climb-cmd-mps">
      <function>
        <product>
          <property> ap/altitude-gain </property>
          <difference>
            <product> <property> ap/target-altitude-ft </property> <value> 0.3048 </value> </product>
            <property> position/h-sl-meters </property>
          </difference>
        </product>
      </function>
      <clipto> <min> -ap/climb-limit-mps </min> <max> ap/climb-limit-mps </max> </clipto>
    </fcs_function>

    <fcs_function name="ap/climb-error-mps">
      <function>
        <difference>
          <property> ap/climb-cmd-mps </property>
          <product> <property> velocities/h-dot-fps </property> <value> 0.3048 </value> </product>
        </difference>
      </function>
    </fcs_function>

    <!-- Stop integrating while the pitch command is at its limit. -->
    <switch name="ap/climb-windup">
      <default value="0"/>
      <test logic="AND" value="1">
        ap/pitch-cmd-rad ge ap/pitch-limit-rad
        ap/climb-error-mps gt 0
      </test>
      <test logic="AND" value="1">
        ap/pitch-cmd-rad le -ap/pitch-limit-rad
        ap/climb-error-mps lt 0
      </test>
    </switch>

    <pid name="ap/climb-pi">
      <input> ap/climb-error-mps </input>
      <kp> 0.06 </kp>
      <ki> 0.02 </ki>
      <kd> 0.0 </kd>
      <trigger> ap/climb-windup </trigger>
    </pid>

    <fcs_function name="ap/pitch-cmd-rad">
      <function>
        <sum>
          <property> ap/climb-pi </property>
          <!-- flight-path angle feed-forward: gamma = climb rate / airspeed -->
          <quotient>
            <property> ap/climb-cmd-mps </property>
            <max>
              <value> 5.0 </value>
              <product> <property> velocities/vtrue-fps </property> <value> 0.3048 </value> </product>
            </max>
          </quotient>
        </sum>
      </function>
      <clipto> <min> -ap/pitch-limit-rad </min> <max> ap/pitch-limit-rad </max> </clipto>
    </fcs_function>

    <fcs_function name="ap/pitch-error-rad">
      <function>
        <difference>
          <property> ap/pitch-cmd-rad </property>
          <property> attitude/theta-rad </property>
        </difference>
      </function>
    </fcs_function>

    <switch name="ap/pitch-windup">
      <default value="0"/>
      <test logic="AND" value="1">
        fcs/elevator-cmd-norm le -1
        ap/pitch-error-rad gt 0
      </test>
      <test logic="AND" value="1">
        fcs/elevator-cmd-norm ge 1
        ap/pitch-error-rad lt 0
      </test>
    </switch>

    <pid name="ap/pitch-pi">
      <input> ap/pitch-error-rad </input>
      <kp> 2.5 </kp>
      <ki> 1.5 </ki>
      <kd> 0.0 </kd>
      <trigger> ap/pitch-windup </trigger>
    </pid>

    <!-- Positive elevator is nose down: nose-up error needs negative elevator;
         positive pitch rate is damped with positive elevator. -->
    <fcs_function name="ap/elevator-cmd">
      <function>
        <sum>
          <product> <value> -1 </value> <property> ap/pitch-pi </property> </product>
          <product> <value> 0.25 </value> <property> velocities/q-rad_sec </property> </product>
        </sum>
      </function>
      <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      <output> fcs/elevator-cmd-norm </output>
    </fcs_function>
  </channel>

  <channel name="Speed hold">
    <pure_gain name="ap/speed-target-kts">
      <input> ap/target-speed-kts </input>
      <gain> 1.0 </gain>
      <clipto> <min> ap/speed-min-kts </min> <max> ap/speed-max-kts </max> </clipto>
    </pure_gain>

    <fcs_function name="ap/speed-error-mps">
      <function>
        <product>
          <value> 0.514444 </value>
          <difference>
            <property> ap/speed-target-kts </property>
            <property> velocities/vtrue-kts </property>
          </difference>
        </product>
      </function>
    </fcs_function>

    <switch name="ap/speed-windup">
      <default value="0"/>
      <test logic="AND" value="1">
        ap/throttle-raw ge 1
        ap/speed-error-mps gt 0
      </test>
      <test logic="AND" value="1">
        ap/throttle-raw le 0
        ap/speed-error-mps lt 0
      </test>
    </switch>

    <pid name="ap/speed-pi">
      <input> ap/speed-error-mps </input>
      <kp> 0.10 </kp>
      <ki> 0.03 </ki>
      <kd> 0.0 </kd>
      <trigger> ap/speed-windup </trigger>
    </pid>

    <!-- Level-flight throttle at each target airspeed (measured, docs/aircraft.md). -->
    <fcs_function name="ap/throttle-ff">
      <function>
        <table>
          <independentVar> ap/speed-target-kts </independentVar>
          <tableData>
            25.27  0.114   <!-- 13 m/s -->
            27.21  0.126   <!-- 14 m/s -->
            29.16  0.140   <!-- 15 m/s -->
            31.10  0.158   <!-- 16 m/s -->
            34.99  0.203   <!-- 18 m/s -->
            38.88  0.265   <!-- 20 m/s -->
            42.76  0.341   <!-- 22 m/s -->
            48.60  0.488   <!-- 25 m/s -->
            54.43  0.677   <!-- 28 m/s -->
            58.32  0.829   <!-- 30 m/s -->
          </tableData>
        </table>
      </function>
    </fcs_function>

    <!-- Climb feed-forward: m g (dh/dt) / (efficiency x 1 kW) ~ 0.09 throttle per m/s. -->
    <pure_gain name="ap/throttle-climb-ff">
      <input> ap/climb-cmd-mps </input>
      <gain> 0.09 </gain>
    </pure_gain>

    <summer name="ap/throttle-raw">
      <input> ap/throttle-ff </input>
      <input> ap/throttle-climb-ff </input>
      <input> ap/speed-pi </input>
    </summer>

    <pure_gain name="ap/throttle-cmd">
      <input> ap/throttle-raw </input>
      <gain> 1.0 </gain>
      <clipto> <min> 0 </min> <max> 1 </max> </clipto>
      <output> fcs/throttle-cmd-norm </output>
    </pure_gain>
  </channel>
</system>
