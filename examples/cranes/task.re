# Pick up at P2, P3 and P5 in any order, by any crane, while S1 surveys P1.
(pick2 & pick3 & pick5) & survey
