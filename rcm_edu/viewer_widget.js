// The rcm_edu 3-D view: meshcat's own browser viewer, fed meshcat's msgpack commands over this widget's comm.
//
// Protocol (content JSON, binary buffers):
//   page -> kernel  {kind: "bundle"}                  ask for meshcat's viewer bundle (once per page and version)
//   kernel -> page  {kind: "bundle"} [main.min.js]
//   page -> kernel  {kind: "ready", client}           ask for the whole scene (on start, and to compact the log)
//   kernel -> page  {kind: "scene", to: client, seq} [command, ...]   the scene, addressed to one page
//   kernel -> page  {kind: "commands", seq} [command, ...]            new commands, for every page
// A page keeps the last scene and the commands since, so a view rendered later starts from the same state; it
// asks for a fresh scene every COMPACT_AFTER commands (the kernel answers once idle) and then forgets the log.

const CACHE = "__rcm_edu_meshcat__";
const COMPACT_AFTER = 5000;

function loadMeshCat(model, version) {
  const cache = (window[CACHE] = window[CACHE] || {});
  if (!cache[version]) {
    cache[version] = new Promise((resolve, reject) => {
      const onMessage = (msg, buffers) => {
        if (msg.kind !== "bundle") return;
        model.off("msg:custom", onMessage);
        try {
          // A UMD bundle: with `module` and `exports` given (and no `define`) it fills module.exports, no globals.
          const module = { exports: {} };
          new Function("define", "exports", "module", new TextDecoder().decode(buffers[0]))(
            undefined, module.exports, module);
          resolve(module.exports);
        } catch (error) {
          delete cache[version];
          reject(error);
        }
      };
      model.on("msg:custom", onMessage);
      model.send({ kind: "bundle" });
    });
  }
  return cache[version];
}

function apply(viewer, buffers) {
  for (const b of buffers) {
    viewer.handle_command_bytearray(new Uint8Array(b.buffer, b.byteOffset, b.byteLength));
  }
}

export default () => {
  const client = Math.random().toString(36).slice(2) + Date.now().toString(36);
  let scene = null; // the last scene received: a list of command buffers
  let log = []; // the command batches received since, [{seq, buffers}]
  let logged = 0;
  let asked = false;
  const views = new Set();

  return {
    initialize({ model }) {
      const onMessage = (msg, buffers) => {
        if (msg.kind === "scene" && msg.to === client) {
          scene = { seq: msg.seq, buffers };
          log = [];
          logged = 0;
          asked = false;
          for (const view of views) if (!view.live) view.start();
        } else if (msg.kind === "commands" && scene !== null) {
          log.push({ seq: msg.seq, buffers });
          logged += buffers.length;
          for (const view of views) if (view.live) view.apply(msg.seq, buffers);
          if (logged > COMPACT_AFTER && !asked) {
            asked = true;
            model.send({ kind: "ready", client });
          }
        }
      };
      model.on("msg:custom", onMessage);
      model.send({ kind: "ready", client });
      return () => model.off("msg:custom", onMessage);
    },

    async render({ model, el }) {
      const MeshCat = await loadMeshCat(model, model.get("meshcat_version"));
      const pane = document.createElement("div");
      pane.className = "rcm-edu-view3d";
      pane.style.position = "relative";
      pane.style.width = "100%";
      pane.style.height = `${model.get("height")}px`;
      // MeshCat.Viewer appends its controls to its element's parent: give it a child of our own pane.
      const host = document.createElement("div");
      host.style.width = "100%";
      host.style.height = "100%";
      pane.appendChild(host);
      el.appendChild(pane);
      let frame = 0;
      const view = {
        live: false,
        viewer: null,
        seq: -1,
        start() {
          const viewer = (this.viewer = new MeshCat.Viewer(host, false));
          // meshcat sizes its canvas to the window's height (a full page); here it fills our pane.
          const size = viewer.set_3d_pane_size.bind(viewer);
          viewer.set_3d_pane_size = () => size(host.clientWidth || 1, host.clientHeight || 1);
          viewer.set_3d_pane_size();
          apply(this.viewer, scene.buffers);
          this.seq = scene.seq;
          for (const batch of log) this.apply(batch.seq, batch.buffers);
          this.live = true;
          const loop = () => {
            frame = requestAnimationFrame(loop);
            this.viewer.animator.update();
            if (this.viewer.needs_render) {
              this.viewer.render();
              pane.dataset.paintedSeq = String(this.seq); // the last command batch on screen (tests, benchmarks)
            }
          };
          loop();
        },
        apply(seq, buffers) {
          apply(this.viewer, buffers);
          this.seq = seq;
        },
      };
      views.add(view);
      if (scene !== null) view.start();
      const resize = new ResizeObserver(() => view.viewer && view.viewer.set_3d_pane_size());
      resize.observe(host);
      const onHeight = () => { pane.style.height = `${model.get("height")}px`; };
      model.on("change:height", onHeight);
      return () => {
        model.off("change:height", onHeight);
        resize.disconnect();
        cancelAnimationFrame(frame);
        views.delete(view);
        if (view.viewer) {
          view.viewer.renderer.dispose();
          view.viewer.renderer.forceContextLoss(); // a page has few WebGL contexts: give this one back
        }
      };
    },
  };
};
