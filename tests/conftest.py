import atexit
import os
import shutil
import tempfile

os.environ.setdefault('MUJOCO_GL', 'egl')
# One cache of references for the whole test session, never the user's: a fresh clone's tests neither read
# entries an older search wrote nor leave theirs behind (subprocesses inherit it).
os.environ['CRAWLER_CACHE'] = tempfile.mkdtemp(prefix='crawler-test-cache-')
atexit.register(shutil.rmtree, os.environ['CRAWLER_CACHE'], ignore_errors=True)
