# The paper's case study (Chen, Ding, Stefanescu, Belta, Sec. 5):
# service L4 and then L5, or first H1, then L1 and L2 in any order,
# then H2, and finally L1 and L3 in any order.
L4L5 + H1(L1L2 + L2L1)H2(L1L3 + L3L1)
