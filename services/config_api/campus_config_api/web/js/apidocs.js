// Start-up of the API docs pages (/docs: Swagger UI, /redoc: ReDoc), loaded after the packaged bundles.
// Options come from the page's data-config attribute (no inline script, so the CSP is script-src 'self').
(() => {
  const root = document.querySelector('[data-config]');
  if (!root) return;
  const config = JSON.parse(root.dataset.config);
  if (config.ui === 'swagger') {
    const ui = window.SwaggerUIBundle({
      url: config.url,
      dom_id: '#swagger-ui',
      layout: 'BaseLayout',
      deepLinking: true,
      showExtensions: true,
      showCommonExtensions: true,
      persistAuthorization: false,
      oauth2RedirectUrl: `${location.origin}${config.oauth2RedirectUrl}`,
      presets: [window.SwaggerUIBundle.presets.apis, window.SwaggerUIBundle.SwaggerUIStandalonePreset],
    });
    ui.initOAuth(config.oauth);
    window.ui = ui;
  } else if (config.ui === 'redoc') {
    window.Redoc.init(config.url, { hideDownloadButton: false }, root);
  }
})();
