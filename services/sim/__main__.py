import sys

try:
    from services.sim.camera import prefork
    from services.sim.node import main
except ModuleNotFoundError as exc:
    if exc.name != "pybullet":
        raise
    # A robot-only install (no `sim` extra): one line, not a traceback.
    sys.exit("sim: pybullet is not installed (the sim extra): pip install -e '.[sim]'")

prefork()  # before the node opens its session: the worker forks from one thread
sys.exit(main())
