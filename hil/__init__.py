"""Hardware-in-the-loop bench: JSBSim aircraft on (v)CAN, a radio-link emulator, scenarios,
flight metrics and plots."""
