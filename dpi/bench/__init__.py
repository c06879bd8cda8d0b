"""What the benchmarks measure (step timing and its floor, batched rollouts, training throughput,
scaling, precision, seed spread, hard cases, identifiability, control, the simulator against FleX), as
functions that return numbers and Markdown tables; `benchmarks/<script>.py` are thin command lines."""
