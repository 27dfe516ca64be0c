"""The lift state machine: states, the transition table, detection, and the loop."""
