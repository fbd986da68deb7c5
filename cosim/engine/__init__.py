"""The co-simulation engine: system description, ordering, host-side components (native, FMI 2.0,
FMI 3.0 CS and ME), the fixed-step master, interrupts. Takes FMU paths; never builds."""
