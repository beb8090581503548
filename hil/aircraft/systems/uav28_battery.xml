<?xml version="1.0"?>
<!--
  Battery of the uav28: 6S 10 Ah lithium-polymer pack (22.2 V nominal,
  222 Wh = 799 kJ). Drawn power = shaft power / 0.85 (motor + ESC
  efficiency) + 5 W avionics. hil/fdm.py integrates battery/power-w over each
  run_for() call (trapezoid) into the state of charge, linear in energy used:
  simple, monotonic and good enough for the supervisor's low-battery rules.
-->
<system name="uav28 battery">
  <property value="799200.0"> battery/capacity-j </property>
  <property value="0.85"> battery/drive-efficiency </property>
  <property value="5.0"> battery/avionics-w </property>

  <channel name="Battery">
    <fcs_function name="battery/power-w">
      <function>
        <sum>
          <quotient>
            <product>
              <property> propulsion/engine/power-hp </property>
              <value> 745.7 </value>
            </product>
            <property> battery/drive-efficiency </property>
          </quotient>
          <property> battery/avionics-w </property>
        </sum>
      </function>
    </fcs_function>
  </channel>
</system>
