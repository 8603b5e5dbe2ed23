import subprocess, sys, time, signal, os
cmd = sys.argv[1:] or ["simulate", "--record", "el-centro", "--pga", "0.2", "--controller", "passive:4", "--json"]
bad=0; lats=[]
for i in range(30):
    d = 0.03 + 0.045*i
    p = subprocess.Popen([sys.executable, "-m", "studio.cli", *cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(d); t=time.time(); p.send_signal(signal.SIGINT); o, e = p.communicate(); lat=time.time()-t
    if p.returncode == 0 and i > 20: continue
    if p.returncode != 130 or len(e.strip().splitlines()) != 1:
        print(round(d,2), p.returncode, repr(e[-300:]), repr(o[:60])); bad+=1
    else: lats.append(lat)
lats.sort(); print("bad", bad, "median", lats[len(lats)//2] if lats else None, "max", max(lats) if lats else None)
