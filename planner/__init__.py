"""Pure planning core: scenario in, plan out. No I/O, sockets, clocks or printing."""
