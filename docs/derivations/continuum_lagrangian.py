"""Symbolic derivation of the continuum robot's model (001 eqs. 1-16) from its energies.

Not part of robocosim (sympy is not a dependency): the closed forms it prints are written
out in plant_models/continuum.py, and tests/models/test_continuum.py checks them numerically by an
independent route. Rerun with ``pip install sympy && python docs/derivations/continuum_lagrangian.py``.
"""
import sympy as sp
s1,s2,s3,t1,t2,t3 = sp.symbols('s1 s2 s3 th1 th2 th3', real=True)
ds = sp.symbols('ds1 ds2 ds3 dth1 dth2 dth3', real=True)
q = sp.Matrix([s1,s2,s3,t1,t2,t3]); qd = sp.Matrix(ds)
m1,m2,m3,I1,I2,I3,g,l = sp.symbols('m1 m2 m3 I1 I2 I3 g l', positive=True)
k = sp.symbols('k11 k21 k12 k22 k13 k23'); c = sp.symbols('c11 c21 c12 c22 c13 c23')
s0 = sp.symbols('s01 s02 s03')
# positions (x along n1, z along n3), n3 along gravity
p1 = sp.Matrix([0, s1])
p2 = sp.Matrix([s2*sp.sin(t1), s1 + s2*sp.cos(t1)])
p3 = p2 + sp.Matrix([s3*sp.sin(t1+t2), s3*sp.cos(t1+t2)])
def vel(p): return p.jacobian(q)*qd
T = sp.Rational(1,2)*(m1*(vel(p1).dot(vel(p1))) + m2*vel(p2).dot(vel(p2)) + m3*vel(p3).dot(vel(p3))) \
  + sp.Rational(1,2)*(I1*ds[3]**2 + I2*(ds[3]+ds[4])**2 + I3*(ds[3]+ds[4]+ds[5])**2)
V = -g*(m1*p1[1] + m2*p2[1] + m3*p3[1])
for i in range(3):
    V += sp.Rational(1,2)*k[2*i]*(q[i] + l/2*q[3+i] - s0[i])**2 + sp.Rational(1,2)*k[2*i+1]*(q[i] - l/2*q[3+i] - s0[i])**2
R = 0
for i in range(3):
    R += sp.Rational(1,2)*c[2*i]*(qd[i] + l/2*qd[3+i])**2 + sp.Rational(1,2)*c[2*i+1]*(qd[i] - l/2*qd[3+i])**2
D = sp.simplify(sp.hessian(T, qd))
G = sp.simplify(sp.Matrix([sp.diff(V, x) for x in q]))
B = sp.simplify(sp.hessian(R, qd))
C = sp.zeros(6,6)
for i in range(6):
    for j in range(6):
        C[i,j] = sp.simplify(sum(sp.Rational(1,2)*(sp.diff(D[i,j],q[kk]) + sp.diff(D[i,kk],q[j]) - sp.diff(D[j,kk],q[i]))*qd[kk] for kk in range(6)))
print("D ="); sp.pprint(D, wrap_line=False)
print("G ="); [print(i+1, G[i]) for i in range(6)]
print("damping B ="); sp.pprint(B, wrap_line=False)
print("C (Christoffel) nonzero entries:")
for i in range(6):
    for j in range(6):
        if C[i,j] != 0: print(f"C[{i+1},{j+1}] =", sp.factor(C[i,j]))
h = sp.simplify(C*qd)
print("C qd:"); [print(i+1, sp.expand(sp.trigsimp(h[i]))) for i in range(6)]
# Euler-Lagrange check
qdd = sp.symbols('a1:7'); 
Ddot = D.diff(sp.Symbol('t')) if False else sp.Matrix(6,6, lambda i,j: sum(sp.diff(D[i,j], q[kk])*qd[kk] for kk in range(6)))
N = sp.simplify(Ddot - 2*C); print("skew:", sp.simplify(N + N.T) == sp.zeros(6,6))
# generalized forces by virtual work of module forces applied at mass points along module axis + rod torques
F = sp.symbols('F11 F21 F12 F22 F13 F23')
e1 = sp.Matrix([0,1]); e2 = sp.Matrix([sp.sin(t1), sp.cos(t1)]); e3 = sp.Matrix([sp.sin(t1+t2), sp.cos(t1+t2)])
Q = (p1.jacobian(q).T*e1*(F[0]+F[1]) + p2.jacobian(q).T*e2*(F[2]+F[3]) + p3.jacobian(q).T*e3*(F[4]+F[5]))
ang = [sp.Matrix([[0,0,0,1,0,0]]), sp.Matrix([[0,0,0,1,1,0]]), sp.Matrix([[0,0,0,1,1,1]])]
for i in range(3):
    Q += ang[i].T*(l/2)*(F[2*i]-F[2*i+1])
Q = sp.simplify(Q)
Fc = Q.jacobian(sp.Matrix(F)); print("Fcoeff ="); sp.pprint(sp.simplify(Fc), wrap_line=False)
print("det Fcoeff =", sp.simplify(Fc.det()))

print("\n# ---- code for C ----")
S1,C1,S2,C2,S12,C12 = sp.symbols('S1 C1 S2 C2 S12 C12')
rep = {sp.sin(t1+t2): S12, sp.cos(t1+t2): C12, sp.sin(t1): S1, sp.cos(t1): C1, sp.sin(t2): S2, sp.cos(t2): C2}
names = dict(zip(ds, ['ds1','ds2','ds3','dt1','dt2','dt3']))
for i in range(6):
    for j in range(6):
        if C[i,j] != 0:
            e = sp.expand(C[i,j]).subs(rep)
            e = sp.collect(sp.expand(e), [m2, m3])
            print(f"c[{i},{j}] = {sp.pycode(e)}")
