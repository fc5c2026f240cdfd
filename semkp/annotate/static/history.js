// Undo / redo of one scan's keypoints. A state is an array of m entries, each
// [x, y, z] (metres) or null (not placed); states are copied, never shared.

const copy = (state) => state.map((p) => (p ? p.slice() : null));

export class History {
  constructor(state) { this.reset(state); }

  /** Start over from `state` (a scan was opened); nothing to undo. */
  reset(state) {
    this.current = copy(state);
    this.undoStack = [];
    this.redoStack = [];
  }

  /** Make `state` current as one undoable step (redo is cleared). */
  push(state) {
    this.undoStack.push(this.current);
    this.current = copy(state);
    this.redoStack = [];
  }

  /** Replace the current state without a new step (a drag in progress). */
  replace(state) { this.current = copy(state); }

  /** End a drag: one undoable step from `before` (the state when it started) to now. */
  commitFrom(before) {
    if (sameState(before, this.current)) return;
    this.undoStack.push(copy(before));
    this.redoStack = [];
  }

  undo() {
    if (!this.undoStack.length) return false;
    this.redoStack.push(this.current);
    this.current = this.undoStack.pop();
    return true;
  }

  redo() {
    if (!this.redoStack.length) return false;
    this.undoStack.push(this.current);
    this.current = this.redoStack.pop();
    return true;
  }

  get canUndo() { return this.undoStack.length > 0; }
  get canRedo() { return this.redoStack.length > 0; }
  state() { return copy(this.current); }
}

/** Whether two states hold the same keypoints (the page is "unsaved" when not). */
export function sameState(a, b) {
  if (!a || !b || a.length !== b.length) return false;
  return a.every((p, j) => (p === null ? b[j] === null
    : b[j] !== null && p.every((v, k) => v === b[j][k])));
}
