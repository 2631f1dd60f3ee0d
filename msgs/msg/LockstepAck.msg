# Flow control in the deterministic (sim-time) mode: a node has finished block `block`.
string node                    # name of the acknowledging node
uint64 block                   # index of the last block fully processed and published
