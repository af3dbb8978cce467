// skillbank's pages: the compose form (formula check, submission, job progress), a training's
// cancel button, and live progress of compositions, trainings and jobs. Talks only to this
// server. The browser's session cookie (HttpOnly: this script never sees the token) goes with
// every request by itself; a write also carries the session's CSRF token, which the page holds
// in its csrf-token meta tag.
"use strict";

function writeHeaders() {
  const meta = document.querySelector('meta[name="csrf-token"]');
  return meta ? { "X-CSRF-Token": meta.content } : {};
}

async function getJSON(url) {
  const answer = await fetch(url, { credentials: "same-origin" });
  let body = null;
  try { body = await answer.json(); } catch (e) { body = null; }
  return { ok: answer.ok, status: answer.status, body: body };
}

function errorOf(result) {
  const error = result.body && result.body.error;
  if (error) return error;
  return { code: "http_" + result.status, message: "the server answered " + result.status, details: {} };
}

function busy(status) { return status === "queued" || status === "running"; }

// -- the compose form ---------------------------------------------------------------------

function setupCompose(form) {
  const api = form.dataset.api;
  const formula = document.getElementById("formula");
  const caret = document.getElementById("formula-caret");
  const status = document.getElementById("formula-status");
  const submitError = document.getElementById("submit-error");

  let timer = null;
  let asked = 0;
  async function check() {
    const text = formula.value;
    const mine = ++asked;
    if (!text.trim()) {
      status.textContent = ""; status.className = "check"; caret.hidden = true;
      return;
    }
    const result = await getJSON("/ui/check?formula=" + encodeURIComponent(text));
    if (mine !== asked) return;  // an older answer than the text now in the box
    if (result.ok) {
      const ops = result.body.operands.map((o) => o.skill + "@" + o.version).join(", ");
      status.className = "check ok";
      status.dataset.column = "";
      status.textContent = "✓ " + result.body.formula + " (" + ops + ")";
      caret.hidden = true;
      return;
    }
    const error = errorOf(result);
    const column = error.details && error.details.column;
    status.className = "check error";
    status.dataset.code = error.code;
    status.dataset.column = column ? String(column) : "";
    status.textContent = error.message.split("\n")[0].replace(/:$/, "");
    if (column) {
      caret.textContent = text + "\n" + " ".repeat(column - 1) + "^";
      caret.hidden = false;
    } else {
      caret.hidden = true;
    }
  }
  formula.addEventListener("input", () => { clearTimeout(timer); timer = setTimeout(check, 150); });
  if (formula.value) check();

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    submitError.hidden = true;
    const body = { formula: formula.value, method: document.getElementById("method").value };
    const extraction = document.getElementById("extraction").value;
    if (extraction) body.extraction = extraction;
    const episodes = parseInt(document.getElementById("episodes").value || "0", 10);
    if (episodes > 0) body.validate = { episodes: episodes, seed: 0 };
    const answer = await fetch(api + "/compositions", {
      method: "POST",
      credentials: "same-origin",
      headers: Object.assign({ "Content-Type": "application/json" }, writeHeaders()),
      body: JSON.stringify(body),
    });
    let data = null;
    try { data = await answer.json(); } catch (e) { data = null; }
    if (!answer.ok) {
      const error = errorOf({ status: answer.status, body: data });
      submitError.textContent = answer.status + " " + error.code + ": " + error.message;
      submitError.dataset.status = String(answer.status);
      submitError.hidden = false;
      return;
    }
    const id = data.composition.id;
    if (!data.job) { window.location.assign("/compositions/" + id); return; }
    followJob(api, data.job.id, () => window.location.assign("/compositions/" + id));
  });
}

function followJob(api, jobId, done) {
  document.getElementById("job").hidden = false;
  document.getElementById("job-id").textContent = jobId;
  async function poll() {
    const result = await getJSON(api + "/jobs/" + jobId);
    if (!result.ok) { setTimeout(poll, 1000); return; }
    const job = result.body;
    const status = document.getElementById("job-status");
    status.textContent = job.status;
    status.className = "status status-" + job.status;
    document.getElementById("job-progress").value = job.progress;
    document.getElementById("job-message").textContent = job.error || job.message;
    if (!busy(job.status)) { done(job); return; }
    setTimeout(poll, 300);
  }
  poll();
}

// -- a training's cancel button -------------------------------------------------------------

function setupCancel(form) {
  const error = document.getElementById("cancel-error");
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    error.hidden = true;
    const url = form.dataset.api + "/trainings/" + form.dataset.id + "/cancel";
    const answer = await fetch(url, {
      method: "POST", credentials: "same-origin", headers: writeHeaders(),
    });
    let data = null;
    try { data = await answer.json(); } catch (e) { data = null; }
    if (!answer.ok) {
      const e = errorOf({ status: answer.status, body: data });
      error.textContent = answer.status + " " + e.code + ": " + e.message;
      error.dataset.status = String(answer.status);
      error.hidden = false;
      return;
    }
    window.location.reload();
  });
}

// -- live pages ---------------------------------------------------------------------------

function setupLive(live) {
  const url = live.dataset.poll;
  async function poll() {
    const result = await getJSON(url);
    if (result.ok && result.body) {
      const c = result.body;
      if (Array.isArray(c.data)) {  // a list of jobs: reload while any runs
        setTimeout(() => window.location.reload(), 1500);
        return;
      }
      const bar = live.querySelector("progress");
      if (bar) bar.value = c.progress;
      const message = document.getElementById("live-message");
      if (message && c.message !== undefined) message.textContent = c.message;
      const pending = busy(c.status) || (c.validations || []).some((v) => busy(v.status));
      if (!pending) { window.location.reload(); return; }
    }
    setTimeout(poll, 500);
  }
  setTimeout(poll, 300);
}

document.addEventListener("DOMContentLoaded", () => {
  const form = document.getElementById("compose");
  if (form) setupCompose(form);
  const cancel = document.getElementById("cancel");
  if (cancel) setupCancel(cancel);
  const live = document.getElementById("live");
  if (live && live.dataset.poll) setupLive(live);
});
