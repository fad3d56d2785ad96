"""Write the scene files of scenes/robotics from the Python builders of previs.control.robots.

python examples/write_robot_scenes.py [DIR]    (default: scenes/robotics)
"""

import sys
from pathlib import Path

from previs import scenefile
from previs.control import robots

HERE = Path(__file__).resolve().parent.parent / "scenes" / "robotics"

if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    for name, scene in robots.robot_scenes().items():
        scenefile.save(scene, out / name)
        print("wrote", out / name)
