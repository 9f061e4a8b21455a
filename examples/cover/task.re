# The task of examples/five_cars: all five lifters meet at P4 for H1. Then C1,
# C2 and C3 serve L1, L2 and L3 in any order and meet at P5 for H2, while
# C4 serves L4 or C5 serves L5. Finally three lifters meet at P2 for H3.
H1 ((L1 & L2 & L3) H2 & (L4 | L5)) H3
