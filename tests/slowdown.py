"""A test-only Lightning callback that makes training steps slow, so a test can kill a
run inside an epoch whatever else loads the machine. It only sleeps: results are
unchanged."""
import time

import lightning as L


class SleepPerBatch(L.Callback):
    def __init__(self, seconds: float = 0.4, from_epoch: int = 1):
        self.seconds, self.from_epoch = seconds, from_epoch

    def on_train_batch_end(self, trainer, *args, **kwargs):
        if trainer.current_epoch >= self.from_epoch:
            time.sleep(self.seconds)
