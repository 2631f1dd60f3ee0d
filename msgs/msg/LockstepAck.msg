# Flow control in the deterministic (sim-time) mode.  Every lockstep participant publishes
# how many blocks of the run it has fully processed (and published its outputs for);
# 0 means "ready, nothing processed yet".  The time master (gust_generator) publishes block
# b only while b < min over participants of `blocks_done` + window.
string node                    # fully qualified name of the acknowledging node
uint64 blocks_done             # number of blocks fully processed
