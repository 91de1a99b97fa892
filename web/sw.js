// HaemoLab's service worker: the app works offline after its first load.
//
// Strategy: network first, cache as fallback. Every successful same-origin GET refreshes
// the cache, so an online user always gets the newest build (file names are stable:
// Trunk.toml sets filehash = false), and an offline user gets the last one seen.
// Registered by boot.js unless the URL has `?dev` or `#dev`.

const CACHE = "haemolab-v1";
const APP_FILES = [
  "./",
  "./index.html",
  "./boot.js",
  "./style.css",
  "./haemolab.js",
  "./haemolab_bg.wasm",
  "./manifest.json",
  "./assets/icons/favicon-32.png",
  "./assets/icons/icon-192.png",
  "./assets/icons/icon-512.png",
];

self.addEventListener("install", (event) => {
  event.waitUntil(
    caches
      .open(CACHE)
      .then((cache) => cache.addAll(APP_FILES.map((f) => new Request(f, { cache: "reload" }))))
      .then(() => self.skipWaiting()),
  );
});

self.addEventListener("activate", (event) => {
  event.waitUntil(
    caches
      .keys()
      .then((keys) => Promise.all(keys.filter((k) => k.startsWith("haemolab-") && k !== CACHE).map((k) => caches.delete(k))))
      .then(() => self.clients.claim()),
  );
});

self.addEventListener("fetch", (event) => {
  const req = event.request;
  if (req.method !== "GET" || new URL(req.url).origin !== self.location.origin) return;
  event.respondWith(
    fetch(req)
      .then((res) => {
        if (res.ok && res.type === "basic") {
          const copy = res.clone();
          caches.open(CACHE).then((cache) => cache.put(req, copy));
        }
        return res;
      })
      .catch(async () => {
        const cache = await caches.open(CACHE);
        const hit = await cache.match(req, { ignoreSearch: true });
        if (hit) return hit;
        if (req.mode === "navigate") {
          const page = await cache.match("./index.html");
          if (page) return page;
        }
        return Response.error();
      }),
  );
});
