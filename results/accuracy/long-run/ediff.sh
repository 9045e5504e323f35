#!/bin/sh
# usage: ediff.sh RUN.csv REF.csv  -> per common output time (t multiple of 50): t F F_ref rel  I I_ref relI
awk -F, '
FNR==1 { for (i=1;i<=NF;i++) col[FILENAME,$i]=i; next }
FILENAME==ARGV[2] { t=$col[FILENAME,"t"]+0; if (t/50==int(t/50)) { Fr[t]=$col[FILENAME,"energy"]; Ir[t]=$col[FILENAME,"interface"]; cmnr[t]=$col[FILENAME,"c_min"]; cmxr[t]=$col[FILENAME,"c_max"] } next }
{ t=$col[FILENAME,"t"]+0; if (t/50==int(t/50)) { F[t]=$col[FILENAME,"energy"]; I[t]=$col[FILENAME,"interface"]; cmn[t]=$col[FILENAME,"c_min"]; cmx[t]=$col[FILENAME,"c_max"] } }
END { for (t in F) if (t in Fr) { r=(F[t]-Fr[t]); if (r<0) r=-r; r/= (Fr[t]<0?-Fr[t]:Fr[t]); ri=(I[t]-Ir[t]); if(ri<0) ri=-ri; ri/=Ir[t];
   printf "%g %.6f %.6f %.6e %.4f %.4f %.6e %.5f %.5f %.5f %.5f\n", t, F[t], Fr[t], r, I[t], Ir[t], ri, cmn[t], cmnr[t], cmx[t], cmxr[t] } }
' "$1" "$2" | sort -g
