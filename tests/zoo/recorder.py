"""An env wrapper for the zoo's enjoy: it records every step, and writes them out when the env closes."""

import json
import os
from pathlib import Path
from typing import Any

from tests.recorder import Recorder

#: where the steps go (unset: nowhere, as during training)
STEP_LOG = "CRL_ZOO_STEP_LOG"


class StepLog(Recorder):
    """[`Recorder`][] that writes its actions and streaks to ``$CRL_ZOO_STEP_LOG`` at ``close()``
    (the zoo's enjoy closes its env when it is done)."""

    def close(self) -> Any:
        path = os.environ.get(STEP_LOG)
        if path:
            Path(path).write_text(json.dumps({"actions": self.actions, "streaks_before": self.streaks_before}))
        return super().close()
