<?xml version="1.0"?>
<!--
  Electric motor of the bench's uav28 aircraft (written for this project).
  FGElectric model: shaft power = throttle x <power>. 1 kW is a typical
  "outrunner on 6S, 18x8 propeller" size for a 6-8 kg, 2.8 m span airframe
  (about 140 W/kg; level cruise at 20 m/s needs roughly 250 W at the shaft).
-->
<electric_engine name="emotor_1kw">
  <power unit="WATTS"> 1000.0 </power>
</electric_engine>
