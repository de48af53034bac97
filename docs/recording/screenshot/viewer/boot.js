// Boots the Foxglove Studio app from @foxglove/studio-base's browser bundle, whose
// exports the UMD wrapper put on window. Written for this pipeline: in-memory app
// settings and layout storage (so nothing is read from or left in the browser
// profile), the layout given by the screenshot script preloaded as "hhma", and
// only the data sources that open files. The data source and the seek time
// come from the page's URL (?ds=remote-file&ds.url=...&layoutId=hhma&time=...).
(async function boot() {
  const h = window.React.createElement;
  const status = (s) => {
    window.__hhmaBoot = s;
    console.log("[boot] " + s);
  };
  try {
    // The app's strings (without this the UI shows i18n keys).
    await window.initI18n();
    // A fresh profile: mark the panels' settings tooltips as seen, so none covers a panel.
    localStorage.setItem(
      "studio.profile-data",
      JSON.stringify({
        onboarding: {
          settingsTooltipShownForPanelTypes: ["3D", "map", "Plot", "RawMessages", "ImageViewPanel", "Image"],
        },
      }),
    );
    // ?sidebar=closed (screenshot.mjs --no-sidebar): start with the left sidebar (Data source,
    // topics) closed, so the panels get the whole width. The app keeps that state in the
    // persisted "fox.workspace" store; sidebarItem null means no item selected.
    if (new URLSearchParams(window.location.search).get("sidebar") === "closed") {
      localStorage.setItem("fox.workspace", JSON.stringify({ state: { sidebarItem: null }, version: 0 }));
    }
    status("fetching layout");
    const layoutData = await (await fetch("/layout.json")).json();

    class MemoryAppConfiguration {
      constructor(values) {
        this.values = new Map(Object.entries(values));
        this.listeners = new Map();
      }
      get(key) {
        return this.values.get(key);
      }
      async set(key, value) {
        this.values.set(key, value);
        for (const cb of this.listeners.get(key) ?? []) cb(value);
      }
      addChangeListener(key, cb) {
        if (!this.listeners.has(key)) this.listeners.set(key, new Set());
        this.listeners.get(key).add(cb);
      }
      removeChangeListener(key, cb) {
        this.listeners.get(key)?.delete(cb);
      }
    }

    class MemoryLayoutStorage {
      constructor() {
        this.byNamespace = new Map();
      }
      ns(namespace) {
        if (!this.byNamespace.has(namespace)) this.byNamespace.set(namespace, new Map());
        return this.byNamespace.get(namespace);
      }
      async list(namespace) {
        return [...this.ns(namespace).values()];
      }
      async get(namespace, id) {
        return this.ns(namespace).get(id);
      }
      async put(namespace, layout) {
        this.ns(namespace).set(layout.id, layout);
        return layout;
      }
      async delete(namespace, id) {
        this.ns(namespace).delete(id);
      }
      async importLayouts({ fromNamespace, toNamespace }) {
        for (const layout of await this.list(fromNamespace)) await this.put(toNamespace, layout);
      }
    }

    const layoutStorage = new MemoryLayoutStorage();
    await layoutStorage.put("local", {
      id: "hhma",
      name: "hhma",
      permission: "CREATOR_WRITE",
      baseline: { data: layoutData, savedAt: new Date().toISOString() },
      working: undefined,
      syncInfo: undefined,
    });

    const S = window.AppSetting;
    const appConfiguration = new MemoryAppConfiguration({
      [S.COLOR_SCHEME]: "dark",
      [S.TIMEZONE]: "UTC",
      // ?timeformat=SEC (screenshot.mjs --time-format sec): times as seconds (142.000000000)
      // instead of the time of day, for recordings whose clock starts at 0 (hhma's sim time).
      [S.TIME_FORMAT]: new URLSearchParams(window.location.search).get("timeformat") === "SEC" ? "SEC" : "TOD",
      [S.TELEMETRY_ENABLED]: false,
      [S.CRASH_REPORTING_ENABLED]: false,
      [S.UPDATES_ENABLED]: false,
      [S.HIDE_SIGN_IN_PROMPT]: true,
      [S.SHOW_OPEN_DIALOG_ON_STARTUP]: false,
      [S.LAUNCH_PREFERENCE]: "web",
    });

    const dataSources = [new window.RemoteDataSourceFactory(), new window.McapLocalDataSourceFactory()];

    status("rendering");
    window.ReactDOM.render(
      h(window.App, {
        deepLinks: [window.location.href],
        dataSources,
        appConfiguration,
        layoutStorage,
        extensionLoaders: [],
        enableGlobalCss: true,
      }),
      document.getElementById("root"),
    );
    status("rendered");
  } catch (err) {
    status("error: " + (err && err.stack ? err.stack : String(err)));
  }
})();
